"""Recent plans kept in memory for ``GET /plans/{id}`` (the viewer and the page read them).

Bounded by count and by bytes: the oldest plans are dropped first, and a plan larger than the
whole byte bound is not kept at all (it is still returned to the client that asked for it).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

from ..schemas import PlanSummary


@dataclass(frozen=True)
class StoredPlan:
    summary: PlanSummary
    body: bytes  # the response JSON exactly as POST /plan returned it


class PlanStore:
    def __init__(self, capacity: int, max_bytes: int):
        self.capacity = capacity
        self.max_bytes = max_bytes
        self._plans: OrderedDict[str, StoredPlan] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def put(self, plan: StoredPlan) -> bool:
        """Keep ``plan``; False if it is too large to keep (or the store holds nothing)."""
        size = len(plan.body)
        if self.capacity == 0 or size > self.max_bytes:
            return False
        with self._lock:
            old = self._plans.pop(plan.summary.id, None)
            if old is not None:
                self._bytes -= len(old.body)
            self._plans[plan.summary.id] = plan
            self._bytes += size
            while len(self._plans) > self.capacity or self._bytes > self.max_bytes:
                _, dropped = self._plans.popitem(last=False)
                self._bytes -= len(dropped.body)
        return True

    def get(self, plan_id: str) -> StoredPlan | None:
        with self._lock:
            return self._plans.get(plan_id)

    def summaries(self) -> list[PlanSummary]:
        """Newest first."""
        with self._lock:
            return [p.summary for p in reversed(self._plans.values())]

    def __len__(self) -> int:
        with self._lock:
            return len(self._plans)
