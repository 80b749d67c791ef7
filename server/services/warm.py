"""Imported by the planning processes' forkserver (its preload): the planner imported and its
compiled kernels loaded once there, so that every planning process forked from it starts warm."""

from . import planning

planning.warm_up()
