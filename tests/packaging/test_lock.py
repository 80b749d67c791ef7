"""``requirements.lock`` (pip-tools): the exact versions ``make`` and the Dockerfile install.

- it agrees with ``pyproject.toml`` (``scripts/check_lock.py``, which ``make test`` also runs
  before anything else), and the check fails, naming the package, on a range the lock does
  not satisfy or a dependency it lacks;
- it holds exact pins only, written by the command ``make lock`` runs (the extras of
  ``EXTRAS``), with no machine's index or wheel folder in it;
- the environment ``make`` installed is the lock's, version for version.
"""

from __future__ import annotations

import importlib.metadata
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LOCK = ROOT / "requirements.lock"
PYPROJECT = ROOT / "pyproject.toml"
CHECK = ROOT / "scripts" / "check_lock.py"
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)")


def check(pyproject: Path = PYPROJECT, lock: Path = LOCK) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(CHECK), "--pyproject", str(pyproject), "--lock", str(lock)],
                          capture_output=True, text=True, timeout=60)


def pins() -> dict[str, str]:
    return {m.group(1): m.group(2) for line in LOCK.read_text().splitlines() if (m := PIN.match(line))}


def test_the_lock_agrees_with_pyproject():
    done = check()
    assert done.returncode == 0, done.stderr


def test_a_range_the_lock_does_not_satisfy_fails_naming_it(tmp_path):
    redis_pin = pins()["redis"]
    text = PYPROJECT.read_text()
    assert '"redis>=5,<9"' in text
    changed = tmp_path / "pyproject.toml"
    changed.write_text(text.replace('"redis>=5,<9"', f'"redis>{redis_pin}"'))
    done = check(pyproject=changed)
    assert done.returncode == 1
    assert f"the lock pins redis=={redis_pin}, outside that range" in done.stderr and "make lock" in done.stderr


def test_a_dependency_missing_from_the_lock_fails_naming_it(tmp_path):
    lock = tmp_path / "requirements.lock"
    lock.write_text("\n".join(line for line in LOCK.read_text().splitlines() if not line.startswith("tqdm==")))
    done = check(lock=lock)
    assert done.returncode == 1 and "tqdm" in done.stderr and "is not in the lock" in done.stderr


def test_the_lock_is_exact_pins_written_by_make_lock():
    text = LOCK.read_text()
    makefile = (ROOT / "Makefile").read_text()
    extras = re.search(r"^EXTRAS\s*:=\s*(\S+)", makefile, re.M).group(1)
    assert f"--extra={extras}" in text  # the header: the command that wrote it, with make lock's extras
    assert "--extra-index-url" not in text and "--find-links" not in text and "file://" not in text
    for line in text.splitlines():
        if line.strip() and not line.startswith((" ", "#")):
            assert PIN.match(line), line
    assert {"fastapi", "redis", "tqdm", "ray", "pytest", "casadi"} <= set(pins())


def test_the_environment_make_installed_is_the_locks():
    if not (ROOT / ".venv" / ".installed").exists() or not sys.prefix.startswith(str(ROOT / ".venv")):
        pytest.skip("not the virtual environment make installs (.venv)")
    wrong = {}
    for name, version in pins().items():
        try:
            installed = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            installed = None
        if installed != version:
            wrong[name] = (version, installed)
    assert not wrong, f"pinned vs installed: {wrong}"
