"""Does ``requirements.lock`` still agree with ``pyproject.toml``?

    .venv/bin/python scripts/check_lock.py            # make test runs it first
    .venv/bin/python scripts/check_lock.py --pyproject pyproject.toml --lock requirements.lock

Every requirement of ``pyproject.toml`` (the dependencies and every optional extra) must be
pinned in the lock (``name==version``, names compared normalised) at a version its range
allows (``packaging``'s specifiers, pre-releases included when pinned). A requirement whose
environment marker does not apply here is skipped. Exit status 0: they agree; 1: they do not,
each disagreement named, and the command that refreshes the lock (``make lock``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def pins(lock_text: str) -> dict[str, Version]:
    """``name==version`` lines of a pip-compile output (comments, options, hashes ignored)."""
    out = {}
    for raw in lock_text.splitlines():
        line = raw.split("#", 1)[0].strip().rstrip("\\").strip()
        if not line or line.startswith("-"):
            continue
        req = Requirement(line)
        specs = list(req.specifier)
        if len(specs) != 1 or specs[0].operator not in ("==", "==="):
            raise ValueError(f"not an exact pin in the lock: {raw.strip()!r}")
        out[canonicalize_name(req.name)] = Version(specs[0].version)
    return out


def requirements(pyproject_text: str) -> list[tuple[str, Requirement]]:
    """(where, requirement) for the dependencies and every optional extra."""
    project = tomllib.loads(pyproject_text)["project"]
    found = [("dependencies", Requirement(r)) for r in project.get("dependencies", [])]
    for extra, reqs in project.get("optional-dependencies", {}).items():
        found += [(f"optional-dependencies.{extra}", Requirement(r)) for r in reqs]
    return found


def disagreements(pyproject_text: str, lock_text: str) -> list[str]:
    pinned = pins(lock_text)
    problems = []
    for where, req in requirements(pyproject_text):
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        name = canonicalize_name(req.name)
        if name not in pinned:
            problems.append(f"{req} ({where}) is not in the lock")
        elif not req.specifier.contains(pinned[name], prereleases=True):
            problems.append(f"{req} ({where}): the lock pins {req.name}=={pinned[name]}, outside that range")
    return problems


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Check that requirements.lock satisfies pyproject.toml.")
    ap.add_argument("--pyproject", type=Path, default=ROOT / "pyproject.toml")
    ap.add_argument("--lock", type=Path, default=ROOT / "requirements.lock")
    args = ap.parse_args(argv)
    if not args.lock.exists():
        print(f"error: {args.lock} is missing: run `make lock` to write it", file=sys.stderr)
        return 1
    try:
        problems = disagreements(args.pyproject.read_text(), args.lock.read_text())
    except ValueError as exc:
        print(f"error: {args.lock}: {exc}", file=sys.stderr)
        return 1
    if problems:
        print(f"error: {args.lock.name} disagrees with {args.pyproject.name}:", file=sys.stderr)
        for p in problems:
            print(f"  - {p}", file=sys.stderr)
        print("refresh the lock with `make lock` (and commit it), or fix the range in pyproject.toml", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
