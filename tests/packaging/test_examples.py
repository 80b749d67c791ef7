"""Every script in examples/ runs as its docstring says and prints what it promises.

Each is run as a user would (a fresh interpreter from the clone's folder); the one that
calls the service gets a real one (``ocqs serve`` on a free loopback port).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers.browser import running_service

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = sorted((ROOT / "examples").glob("[0-9][0-9]_*.py"))


def run(script: Path, *args: str, **env: str) -> str:
    environ = {**os.environ, **env}
    out = subprocess.run([sys.executable, str(script), *args], cwd=ROOT, capture_output=True, text=True,
                         timeout=600, env=environ)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def example(prefix: str) -> Path:
    (path,) = [p for p in EXAMPLES if p.name.startswith(prefix)]
    return path


def test_every_example_is_numbered_and_says_what_it_shows():
    assert len(EXAMPLES) >= 5
    for path in EXAMPLES:
        text = path.read_text(encoding="utf-8")
        assert text.startswith('"""'), f"{path.name} has no docstring"
        assert f"examples/{path.name}" in text, f"{path.name}'s docstring does not say how to run it"


def test_01_plans_the_report_case_verified():
    out = run(example("01"))
    assert re.search(r"total time\s+13\.418 s", out), out
    assert "verified     True" in out


def test_02_c2_and_refine_are_verified_and_refine_is_never_slower():
    out = run(example("02"))
    for line in out.strip().splitlines():
        ocqs, refined = (float(x) for x in re.findall(r"(?:OCQS|refined) (\d+\.\d+) s", line))
        assert refined <= ocqs
        assert line.endswith("verified True"), line


def test_03_calls_a_running_service():
    with running_service(viewer=False, example=False) as (base, _health):
        out = run(example("03"), OCQS_URL=base)
    assert re.search(r"plan [0-9a-f]{8}: 13\.418 s, lower bound 12\.885 s, verified True", out), out
    assert "read back: True" in out


def test_04_writes_an_offline_animation(tmp_path):
    html = tmp_path / "puma.html"
    out = run(example("04"), str(html))
    assert "verified True" in out
    assert html.stat().st_size > 100_000 and "__VISER_EMBED_DATA__" in html.read_text(encoding="utf-8")


def test_05_plans_seven_joints_without_a_robot():
    out = run(example("05"))
    assert out.startswith("7 joints") and out.strip().endswith("verified True"), out


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_every_example_has_its_test(path):
    assert f'example("{path.name[:2]}")' in Path(__file__).read_text(encoding="utf-8")
