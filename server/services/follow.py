"""The viewer following the plan store (``OCQS_VIEWER_FOLLOW=1``): every plan kept, whichever
replica made it.

Without it the viewer shows the plans of its own process. With a store shared by replicas
(Redis, or one SQLite file), one process runs the viewer and follows the store: a daemon
thread asks the store for its newest plans every ``interval`` seconds and hands each new one
to the viewer (:meth:`viewer.PlanViewer.submit`, oldest first, so that "follow latest" ends on
the newest). The viewer shows every owner's plans: put its port behind a proxy that checks
the key (README, *Deploying*). Plans without a robot have no arm to show and are skipped, as
``POST /plan`` skips them.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict

from .store import PlanStore

log = logging.getLogger("ocqs.server")


class StoreFollower:
    def __init__(self, store: PlanStore, viewer, interval: float = 1.0, max_plans: int = 32):
        self.store = store
        self.viewer = viewer
        self.interval = interval
        self.max_plans = max(1, max_plans)
        self._seen: OrderedDict[str, None] = OrderedDict()
        self._stop = threading.Event()
        self._failing = False
        self._thread = threading.Thread(target=self._run, name="ocqs-viewer-follow", daemon=True)
        self._thread.start()

    def poll(self) -> list[str]:
        """Hand the viewer the store's plans it has not seen yet; their ids, oldest first."""
        new = [s for s in self.store.summaries()[: self.max_plans] if s.id not in self._seen]
        shown = []
        for summary in reversed(new):
            self._seen[summary.id] = None
            if summary.robot is None:
                continue
            stored = self.store.get(summary.id)
            if stored is None:  # dropped since the listing
                continue
            self.viewer.submit(stored.body, None, summary.id, summary.robot)
            shown.append(summary.id)
        while len(self._seen) > 4 * self.max_plans:
            self._seen.popitem(last=False)
        return shown

    def _run(self) -> None:
        while True:
            try:
                self.poll()
                if self._failing:
                    log.info("the viewer follows the plan store again")
                self._failing = False
            except Exception:  # a store that does not answer now: try again at the next tick
                if not self._failing:
                    log.exception("the viewer cannot read the plan store; retrying every %g s", self.interval)
                self._failing = True
            if self._stop.wait(self.interval):
                return

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


__all__ = ["StoreFollower"]
