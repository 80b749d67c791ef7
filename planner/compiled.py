"""The compiled kernels: compiled ahead of time when the package's kernel module is built for
this very source, numba's just-in-time compiler otherwise.

Every kernel of the planner is decorated with `njit` from here. Just in time (numba's `njit`,
its cache on disk), a process's first plan pays for importing numba, initialising its compiler
and loading some twenty kernels from the cache: about 1.5 s, where the plan itself takes 15 ms.
Ahead of time (numba's `pycc`), the kernels are one extension module, `planner/_kernels_<h>`,
built by `python -m planner kernels build` (`make` does it), for the argument types listed in
`kernels.json`; <h> is a hash of the source of every kernel module, this file and that list, so
a module built for other source is never loaded (editing a kernel falls back to the JIT until
the next build). A process whose kernels are all ahead of time never imports numba.

An ahead-of-time function checks nothing of its arguments (an integer array read as floats, a
number read as an array: wrong results or a crash), so each call here first matches the
arguments against an exported signature exactly as numba's dispatcher would type them
(`_checker`: the dtype and the number of dimensions of each array, writeable unless the
kernel was typed for a read-only one; a Python or numpy float for float64, an integer that is
not a bool for int64), and anything else goes to the just-in-time kernel of the same
function, compiled on its first such call. Arrays are exported with any layout (numba's "A"), so one export serves contiguous,
Fortran-ordered and strided arrays alike; the results are those of the JIT to the bit (no
fast-math in either, so no reassociation or fused multiply-add: a test compares the two).

`OCQS_KERNELS=jit` forces the JIT (the build itself runs so, and the tests that compare).
"""

from __future__ import annotations

import hashlib
import importlib
import json
import logging
import os
import sys
import types as pytypes
from pathlib import Path

import numpy as np  # the kernel modules' own import: nothing more at start-up

log = logging.getLogger(__name__)
_HERE = Path(__file__).resolve().parent
SIGNATURES = _HERE / "kernels.json"

# Every module with a kernel in it (a helper compiled into another module's kernel counts: its
# source is part of what the extension module was built from). The build refuses to run when a
# decorated function lives elsewhere.
KERNEL_MODULES = (
    "planner.poly",
    "planner.trajectory",
    "planner.connections.c1",
    "planner.connections.table",
    "planner.ocqs.layout",
    "planner.ocqs.pairs",
    "planner.ocqs.search",
    "planner.ocqs.selection",
    "planner.checks.bounds",
    "planner.dynamics.retiming",
)

_SCALARS = {"float64", "int64", "bool"}


def _module_file(name: str) -> Path:
    return _HERE.joinpath(*name.split(".")[1:]).with_suffix(".py")


def source_hash() -> str:
    """A hash of what the ahead-of-time module is built from: the kernel modules, this file and
    the signature list."""
    h = hashlib.sha256()
    for path in [*(_module_file(m) for m in KERNEL_MODULES), Path(__file__).resolve(), SIGNATURES]:
        h.update(path.name.encode())
        h.update(path.read_bytes() if path.exists() else b"")
    return h.hexdigest()[:16]


def module_name() -> str:
    return f"_kernels_{source_hash()}"


_mode: str | None = None  # "aot" or "jit", decided at the first decoration
_aot = None  # the extension module
_exports: dict[str, list[tuple[str, list[str]]]] = {}  # qualified name -> [(export name, arg specs)]
decorated: dict[str, _Kernel] = {}  # qualified name -> its kernel (ahead-of-time mode only)


def _decide() -> None:
    global _mode, _aot
    if _mode is not None:
        return
    _mode = "jit"
    if os.environ.get("OCQS_KERNELS", "auto") == "jit":
        return
    try:
        name = module_name()
        _aot = importlib.import_module(f"planner.{name}")
        table = json.loads(SIGNATURES.read_text())
    except (ImportError, OSError, ValueError):
        return
    for qual, sigs in table.items():
        _exports[qual] = [(export_name(qual, i), sig[:-1]) for i, sig in enumerate(sigs)]
    _mode = "aot"


def mode() -> str:
    """"aot" when the kernels come from the ahead-of-time module, "jit" otherwise."""
    _decide()
    return _mode


def export_name(qual: str, i: int) -> str:
    return f"{qual.replace('.', '_')}__{i}"


def njit(*args, **options):
    """numba's `njit` (the same options), or the ahead-of-time kernel of the function."""
    if len(args) == 1 and callable(args[0]) and not options:
        return _decorate(args[0], {})
    if args:
        raise TypeError("planner.compiled.njit takes options by keyword only")
    return lambda func: _decorate(func, options)


def _decorate(func, options):
    _decide()
    if _mode == "jit":
        import numba

        return numba.njit(**options)(func)
    qual = f"{func.__module__}.{func.__qualname__}"
    kernel = _Kernel(func, options, [(getattr(_aot, name), _checker(spec)) for name, spec in _exports.get(qual, [])])
    decorated[qual] = kernel
    return kernel


def _array_spec(spec: str) -> tuple[str, int, bool]:
    """"float64[2]r" -> ("float64", 2, True): dtype, dimensions, read-only allowed."""
    dtype, rest = spec.split("[")
    return dtype, int(rest.split("]")[0]), rest.endswith("r")


def _checker(spec: list[str]):
    """A function of the argument tuple, True when it matches spec exactly: a float64 is a
    Python or numpy float, an int64 an int (not a bool) in range or a numpy int64, a bool a
    Python or numpy bool; an array is a numpy array (not a subclass) of the dtype and number
    of dimensions, aligned, and writeable unless the spec allows read-only ("float64[2]r").
    Generated as one expression: a call costs about a microsecond."""
    env = {"ndarray": np.ndarray, "int64": np.int64, "bool_": np.bool_}
    conds = [f"len(args) == {len(spec)}"]
    for i, s in enumerate(spec):
        a = f"args[{i}]"
        if s == "float64":
            conds.append(f"isinstance({a}, float)")
        elif s == "int64":
            conds.append(f"((type({a}) is int and {-(2**63)} <= {a} < {2**63}) or type({a}) is int64)")
        elif s == "bool":
            conds.append(f"(type({a}) is bool or type({a}) is bool_)")
        else:
            dtype, ndim, readonly = _array_spec(s)
            env[f"d{i}"] = np.dtype(dtype)
            writeable = "" if readonly else f" and {a}.flags.writeable"
            conds.append(f"(type({a}) is ndarray and ({a}.dtype is d{i} or {a}.dtype == d{i}) and {a}.ndim == {ndim}"
                         f" and {a}.flags.aligned{writeable})")
    exec("def matches(args):\n    return " + " and ".join(conds) + "\n", env)
    return env["matches"]


class _Kernel:
    """A kernel in ahead-of-time mode: the exported function whose signature the arguments
    match, else the function compiled just in time (on its first such call)."""

    def __init__(self, func, options, exports):
        self.py_func = func
        self._options = options
        self._exports = exports
        self._jit = None
        self.__name__ = func.__name__
        self.__qualname__ = func.__qualname__
        self.__module__ = func.__module__
        self.__doc__ = func.__doc__

    def __call__(self, *args, **kwargs):
        if not kwargs:
            for fn, matches in self._exports:
                if matches(args):
                    return fn(*args)
        if self._jit is None:
            log.info("%s.%s: arguments no export takes (%s): compiled just in time", self.__module__,
                     self.__qualname__, ", ".join(_describe(a) for a in args))
        return self.jit()(*args, **kwargs)

    def jit(self):
        """numba's dispatcher of this function, the kernels it calls being numba's too (they
        are this module's wrappers in the function's globals: a copy of them is given to it)."""
        if self._jit is None:
            import numba

            func = self.py_func
            glob = dict(func.__globals__)
            for key in _global_names(func.__code__):
                value = glob.get(key)
                if isinstance(value, _Kernel) and value is not self:
                    glob[key] = value.jit()
            clone = pytypes.FunctionType(func.__code__, glob, func.__name__, func.__defaults__, func.__closure__)
            clone.__qualname__ = func.__qualname__
            clone.__module__ = func.__module__
            clone.__kwdefaults__ = func.__kwdefaults__
            self._jit = numba.njit(**self._options)(clone)
        return self._jit


def _describe(x) -> str:
    if isinstance(x, np.ndarray):
        return f"{x.dtype}[{x.ndim}]" + ("" if x.flags.writeable else "r")
    return type(x).__name__


def _global_names(code) -> set[str]:
    """The global names a function's code (and any code nested in it) refers to."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, pytypes.CodeType):
            names |= _global_names(const)
    return names


# ---- building and recording -------------------------------------------------------------


def _spec_of(t) -> str | None:
    """The argument spec of a numba type, None for a type that is not exported."""
    from numba.core import types

    if isinstance(t, types.Array):
        if str(t.dtype) not in ("float64", "int64", "int32", "int8", "uint8", "bool") or not t.aligned:
            return None
        return f"{t.dtype}[{t.ndim}]" + ("r" if not t.mutable else "")
    if isinstance(t, types.Boolean):
        return "bool"
    if t == types.float64 or t == types.int64:
        return str(t)
    return None


def _return_spec(t) -> str | None:
    """The spec of a return type: none, a scalar, an array or a tuple of them."""
    from numba.core import types

    if isinstance(t, types.NoneType):
        return "none"
    if isinstance(t, types.BaseTuple):
        parts = [_spec_of(x) for x in t.types]
        return None if None in parts else "(" + ",".join(p.rstrip("r") for p in parts) + ")"
    spec = _spec_of(t)
    return None if spec is None else spec.rstrip("r")


def _numba_return(spec: str):
    from numba.core import types

    if spec == "none":
        return types.none
    if spec.startswith("("):
        return types.Tuple(tuple(_numba_type(p) for p in spec[1:-1].split(",")))
    return _numba_type(spec)


def _numba_type(spec: str):
    from numba.core import types

    if spec in _SCALARS:
        return {"float64": types.float64, "int64": types.int64, "bool": types.boolean}[spec]
    dtype, ndim, _ = _array_spec(spec)
    return types.Array(getattr(types, "boolean" if dtype == "bool" else dtype), ndim, "A")


def record(into: dict[str, list[list[str]]]) -> dict[str, list[list[str]]]:
    """Add the signatures every kernel of this (just-in-time) process was called with from
    Python; arrays of any layout, read-only allowed where a call passed one."""
    from numba.core.registry import CPUDispatcher

    for name in KERNEL_MODULES:
        mod = sys.modules.get(name)
        if mod is None:
            continue
        for obj in vars(mod).values():
            if not isinstance(obj, CPUDispatcher) or obj.__module__ != name:
                continue
            qual = f"{name}.{obj.py_func.__qualname__}"
            sigs = into.setdefault(qual, [])
            for cres in obj.overloads.values():
                spec = [_spec_of(t) for t in cres.signature.args]
                ret = _return_spec(cres.signature.return_type)
                if None in spec or ret is None:
                    continue
                spec.append("-> " + ret)
                base = [s.rstrip("r") for s in spec]
                for have in sigs:
                    if [s.rstrip("r") for s in have] == base:  # the same but for read-only arrays
                        have[:] = [h if h.endswith("r") or not s.endswith("r") else s for h, s in zip(have, spec)]
                        break
                else:
                    sigs.append(spec)
    return {k: v for k, v in sorted(into.items()) if v}


def build() -> Path:
    """Compile every signature of kernels.json into the extension module for this source."""
    if mode() != "jit":
        raise RuntimeError("the build runs with the kernels just in time: OCQS_KERNELS=jit")
    import warnings

    import numba
    from numba.core.registry import CPUDispatcher

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", numba.NumbaPendingDeprecationWarning)
        from numba.pycc import CC

    for name in KERNEL_MODULES:
        importlib.import_module(name)
    for mod_name, mod in list(sys.modules.items()):
        if mod_name.startswith("planner") and mod_name not in KERNEL_MODULES:
            for obj in vars(mod).values():
                if isinstance(obj, CPUDispatcher) and obj.__module__ == mod_name:
                    raise RuntimeError(f"{mod_name} has kernels: add it to planner.compiled.KERNEL_MODULES")
    table = json.loads(SIGNATURES.read_text())
    out_dir = _HERE
    name = module_name()
    cc = CC(name)
    cc.output_dir = str(out_dir)
    cc.verbose = False
    for qual, sigs in table.items():
        mod_name, func_name = qual.rsplit(".", 1)
        disp = getattr(importlib.import_module(mod_name), func_name)
        for i, spec in enumerate(sigs):
            argtypes = tuple(_numba_type(s) for s in spec[:-1])
            ret = _numba_return(spec[-1][3:])  # arrays of any layout: numba casts the kernel's own to them
            cc.export(export_name(qual, i), ret(*argtypes))(disp.py_func)
    for old in out_dir.glob("_kernels_*"):
        old.unlink()
    cc.compile()
    return next(out_dir.glob(f"{name}.*"))


def main(argv: list[str]) -> int:
    """``python -m planner kernels build | status | record [pytest arguments]``."""
    if argv[0] == "status":
        print(f"kernels: {mode()} ({module_name()})")
        return 0
    if argv[0] == "build" and mode() == "aot":
        print(f"kernels: up to date ({module_name()})")
        return 0
    if os.environ.get("OCQS_KERNELS") != "jit":  # decided before any kernel module is imported
        import subprocess

        # -P: the package this interpreter has installed, never a source folder that happens
        # to be the working directory (a Dockerfile's WORKDIR holding the copied source)
        env = {**os.environ, "OCQS_KERNELS": "jit"}
        return subprocess.call([sys.executable, "-P", "-m", "planner", "kernels", *argv], env=env)
    if argv[0] == "build":
        path = build()
        print(f"built {path.name}")
        return 0
    import pytest

    class _Recorder:
        def pytest_sessionfinish(self, session):
            old = json.loads(SIGNATURES.read_text()) if SIGNATURES.exists() else {}
            SIGNATURES.write_text(json.dumps(record(old), indent=1) + "\n")

    return pytest.main(argv[1:], plugins=[_Recorder()])
