"""Plan the report's case and write its animation as one self-contained HTML file (the
viewer's scene recorded with viser: open it in a browser, no server needed).

    .venv/bin/python examples/04_view_a_plan_offline.py puma.html
"""

import json
import sys
from pathlib import Path

from planner.wire import PlanRequest, plan_request
from viewer import export_html, load_plan

out = Path(sys.argv[1] if len(sys.argv) > 1 else "puma.html")
request = PlanRequest.model_validate(json.loads((Path(__file__).parent / "puma600_report.json").read_text()))
response = plan_request(request)
out.write_text(export_html(load_plan(response.model_dump(mode="json"), request)), encoding="utf-8")
print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB): {response.total_time:.3f} s, "
      f"verified {response.report.checks.ok}")
