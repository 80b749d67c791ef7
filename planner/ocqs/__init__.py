"""The report's steps (Zalzala & Morris 1988, section III), in the order plan() runs them:

- :mod:`~planner.ocqs.layout`: the layout of cubics and quadratics and the clamped spline
  through all knots (III.1, Appendix A);
- :mod:`~planner.ocqs.pairs`: two-cubic pairs contracted at their velocity peaks and
  time-scaled into the limits (III.2-III.3, the K factor of eqs. 14-17);
  :mod:`~planner.ocqs.scaling`: the K factor over whole pieces (the assumed time);
- :mod:`~planner.ocqs.search`: the search over the pairs' outer knots (III.6);
- :mod:`~planner.ocqs.selection`: in C2, the pairs chosen again for jerk-limited connections;
- :mod:`~planner.ocqs.compensation`: the time compensation (III.4) with the connections of
  :mod:`planner.connections`, kept within the position bounds.
"""
