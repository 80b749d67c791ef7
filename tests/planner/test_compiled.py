"""The kernels compiled ahead of time (planner.compiled): the same plans as numba's JIT to the
bit, a process that plans without importing numba, and arguments the exported signatures do
not take going to the JIT instead of being misread.

The ahead-of-time module is built by `make` (`python -m planner kernels build`) before the
suite runs; these tests are skipped, saying so, where it is not built for this source.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from planner import compiled

ROOT = Path(__file__).resolve().parents[2]

needs_aot = pytest.mark.skipif(compiled.mode() != "aot",
                               reason="the kernels are not built ahead of time for this source "
                                      "(python -m planner kernels build)")

# Plans in a fresh process, printed as digests of their exact pieces, times and bounds: the
# report's case with its dynamics (III.7), and generated problems of every kind, C1 and C2,
# both modes, moving ends and stop pairs among them (tests/helpers/stress.py).
WORKLOAD = r"""
import hashlib, json, sys
import numpy as np
from planner import compiled, plan
from planner.wire import PUMA_EXAMPLE, PlanRequest, plan_request
from tests.helpers import stress

def digest(*arrays):
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()[:20]

out = {"mode": compiled.mode()}
resp = plan_request(PlanRequest.model_validate({**PUMA_EXAMPLE, "sample_rate": 100}))
out["report"] = [resp.total_time, resp.report.lower_bound, resp.report.checks.ok,
                 digest(*[p.coeffs for j in resp.pieces for p in j], [(p.t0, p.t1) for j in resp.pieces for p in j])]
for seed in range(int(sys.argv[1])):
    case = stress.generate(seed, stress.FAST).with_(refine=False)
    try:
        p = plan(case.problem())
    except Exception as exc:  # a refusal is a result too: it must be the same
        out[str(seed)] = type(exc).__name__ + ": " + str(exc)
        continue
    t = p.trajectory
    out[str(seed)] = [p.total_time, p.lower_bound, bool(p.verification.ok), digest(*t.breaks, *t.coeffs, t.via_times)]
print(json.dumps(out))
"""


def _run_workload(env_mode: str, seeds: int) -> dict:
    env = {**os.environ, "OCQS_KERNELS": env_mode, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", WORKLOAD, str(seeds)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=1800)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


@needs_aot
def test_ahead_of_time_plans_are_the_jits_to_the_bit():
    aot = _run_workload("auto", 40)
    jit = _run_workload("jit", 40)
    assert (aot.pop("mode"), jit.pop("mode")) == ("aot", "jit")
    assert aot["report"][2] is True
    assert all(v[2] for v in aot.values() if isinstance(v, list)), "a plan the verifier refused"
    different = {k: (aot[k], jit[k]) for k in jit if aot[k] != jit[k]}
    assert not different, different


@pytest.mark.slow
@needs_aot
def test_ahead_of_time_plans_are_the_jits_to_the_bit_many():
    aot = _run_workload("auto", 600)
    jit = _run_workload("jit", 600)
    assert (aot.pop("mode"), jit.pop("mode")) == ("aot", "jit")
    different = {k: (aot[k], jit[k]) for k in jit if aot[k] != jit[k]}
    assert not different, different


@needs_aot
def test_a_cold_plan_of_the_report_case_never_imports_numba():
    """`python -m planner plan` of the report's case, every kernel from the ahead-of-time module:
    numba is not imported, so nothing is compiled or loaded from its cache."""
    code = ("import runpy, sys; sys.argv = ['planner', 'plan', 'examples/puma600_report.json', '--compact']\n"
            "try:\n    runpy.run_module('planner', run_name='__main__')\n"
            "except SystemExit as e:\n    print('exit', e.code, 'numba' in sys.modules, file=sys.stderr)")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.stderr.strip().splitlines()[-1] == "exit 0 False", done.stderr[-3000:]
    resp = json.loads(done.stdout)
    assert resp["report"]["checks"]["ok"] is True
    assert abs(resp["total_time"] - 13.418) < 1e-3  # the report's case (its torque holds under Table 2)


def _jitted_in(code: str) -> list[str]:
    """Run code in a fresh ahead-of-time process; the kernels it sent to the JIT."""
    prog = ("from planner import compiled\n" + code +
            "\nprint(sorted(q for q, k in compiled.decorated.items() if k._jit is not None))")
    done = subprocess.run([sys.executable, "-c", prog], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return eval(done.stdout.splitlines()[-1])


@needs_aot
def test_arguments_an_export_does_not_take_go_to_the_jit_with_the_same_result():
    """evaluate_pieces is exported for float64 arrays with a writeable output: float32
    coefficients, an integer time array or a read-only output go to numba's JIT (which types
    them itself) rather than being read as float64; the exported call gives the same numbers."""
    code = r"""
import numpy as np
from planner import poly
b = np.array([0.0, 1.0, 2.5]); c = np.array([[1.0, 2.0, 3.0, 4.0], [0.5, -1.0, 0.25, 2.0]])
t = np.linspace(0.0, 2.5, 11)
ref = np.empty(11); poly.evaluate_pieces(b, c, t, 1, ref)
assert not compiled.decorated["planner.poly.evaluate_pieces"]._jit
strided = np.empty((11, 2))[:, 1]
poly.evaluate_pieces(b, c, t, 1, strided)   # any layout is exported: still ahead of time
assert np.array_equal(strided, ref) and not compiled.decorated["planner.poly.evaluate_pieces"]._jit
out = np.empty(11); poly.evaluate_pieces(b, c.astype(np.float32).astype(float), t, 1, out)
tint = np.arange(3); o3 = np.empty(3); poly.evaluate_pieces(b, c, tint, 1, o3)  # int64 times: the JIT's own
o3_ref = np.empty(3); poly.evaluate_pieces(b, c, tint.astype(float), 1, o3_ref)
assert np.array_equal(o3, o3_ref)
"""
    assert _jitted_in(code) == ["planner.poly.evaluate_pieces"]


@needs_aot
def test_a_wrong_array_type_is_never_read_as_the_exported_one():
    """A float array where the export wants int64 indices must not reach the compiled code
    (which would read its bits as integers): numba's JIT types it and refuses it."""
    code = r"""
import numpy as np
from numba.core.errors import TypingError
from planner.checks import bounds
wa = np.array([0, 1]); wb = np.array([1, 2]); wt = np.array([1.0, 2.0])
good = bounds._longest_chain(3, wa, wb, wt)
try:
    bounds._longest_chain(3, wa.astype(float), wb, wt)
except TypingError:
    print("refused", good)
"""
    prog = "from planner import compiled\n" + code
    done = subprocess.run([sys.executable, "-c", prog], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split()[0] == "refused"


def test_every_kernel_module_is_hashed_and_every_signature_parses():
    table = json.loads(compiled.SIGNATURES.read_text())
    assert table, "kernels.json lists no kernel"
    for qual, sigs in table.items():
        assert qual.rsplit(".", 1)[0] in compiled.KERNEL_MODULES, qual
        for sig in sigs:
            assert sig[-1].startswith("-> "), (qual, sig)
            assert compiled._checker(sig[:-1]) is not None
    for name in compiled.KERNEL_MODULES:
        assert compiled._module_file(name).exists(), name
        assert "compiled import njit" in compiled._module_file(name).read_text(), name
    for path in (ROOT / "planner").rglob("*.py"):
        if "njit" in path.read_text() and path.name != "compiled.py":
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            assert name in compiled.KERNEL_MODULES, f"{name} has kernels: list it in KERNEL_MODULES"


def _check(spec: str):
    one = compiled._checker([spec])
    return lambda x: one((x,))


def test_the_argument_checks_take_exactly_what_numba_would_type_so():
    f64, i64, b = _check("float64"), _check("int64"), _check("bool")
    assert f64(1.5) and f64(np.float64(2.0)) and not f64(1) and not f64(np.float32(1.0)) and not f64(True)
    assert i64(3) and i64(np.int64(3)) and not i64(True) and not i64(np.int32(3)) and not i64(2**63) and not i64(1.0)
    assert b(True) and b(np.bool_(False)) and not b(1)
    arr = _check("float64[2]")
    ro = _check("float64[2]r")
    x = np.zeros((2, 3))
    assert arr(x) and arr(x.T) and arr(x[:, ::2]) and not arr(x[0]) and not arr(x.astype(np.float32))
    assert not arr(np.zeros((2, 3), dtype=np.int64)) and not arr(1.0) and not arr(x.tolist())
    y = x.copy()
    y.flags.writeable = False
    assert not arr(y) and ro(y) and ro(x)
    two = compiled._checker(["float64[1]", "int64"])
    assert two((np.zeros(3), 2)) and not two((np.zeros(3),)) and not two((np.zeros(3), 2, 1))
    assert not two((np.zeros(3), 2.0)) and not two((np.zeros(3).view(np.int64), 2))
