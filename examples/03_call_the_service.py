"""Call a running service: POST /plan with the report's case, then read the plan back.

Start the service first (`make run`, or `.venv/bin/ocqs serve`); OCQS_URL says where it is
(default http://127.0.0.1:8000).

    .venv/bin/python examples/03_call_the_service.py
"""

import json
import os
from pathlib import Path

import httpx

url = os.environ.get("OCQS_URL", "http://127.0.0.1:8000")
request = json.loads((Path(__file__).parent / "puma600_report.json").read_text())
request["sample_rate"] = 0  # the exact pieces are the trajectory; no samples needed here

with httpx.Client(base_url=url, timeout=120, trust_env=False) as client:
    resp = client.post("/plan", json=request)
    resp.raise_for_status()  # a 422 names the offending field in its detail
    plan = resp.json()
    again = client.get(f"/plans/{plan['id']}").json()

print(f"plan {plan['id'][:8]}: {plan['total_time']:.3f} s, lower bound {plan['report']['lower_bound']:.3f} s, "
      f"verified {plan['report']['checks']['ok']}")
print(f"read back: {again['total_time'] == plan['total_time']}")
