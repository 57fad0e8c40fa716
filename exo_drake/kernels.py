"""Compiled float kernels made from the same source as the scalar-generic equations.

An equation decorated with ``@kernel`` is written once, in the subset that both NumPy object
arrays (Drake's AutoDiffXd and symbolic Expression) and numba's nopython mode understand: NumPy
ufuncs and arithmetic, integer-array indexing, tuples, and the branch helpers of
``exo_drake.scalar`` (``select``, ``greater``, ``clip``, ``positive_part``, ...), which get numba
implementations here. Called with plain numbers and float arrays it runs numba's compiled
version; any object array (or Drake scalar) runs the plain Python function, so AutoDiff and
symbolic conversion see exactly the same equations. A kernel may call another kernel.

Without numba (``pip install numba``; a dependency, so normally present) or with
``EXO_DRAKE_NO_JIT=1`` in the environment, every call runs the plain function.

Compiled code is cached on disk (numba's ``cache=True``), so a new process (a Monte Carlo worker,
a test) loads it instead of compiling again. The cache lives in a directory named by a hash of
the package's sources (``kernel_cache_dir``; ``NUMBA_CACHE_DIR`` overrides): numba checks only
the file of the function it loads, so a kernel whose callee in another file was edited (a pull,
a local change) would otherwise load the old compiled callee.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import shutil
from pathlib import Path

import numpy as np

from exo_drake import scalar

try:
    if os.environ.get("EXO_DRAKE_NO_JIT"):
        raise ImportError("EXO_DRAKE_NO_JIT is set")
    import numba
    from numba.extending import overload
except ImportError:  # plain Python everywhere
    numba = None

def kernel_cache_dir() -> Path:
    """Where compiled kernels are cached: ``$XDG_CACHE_HOME/exo_drake/numba/<hash>`` (default
    ``~/.cache``), the hash of every source file of the package. Of the directories older
    sources left, the three most recently written are kept (another checkout may be running)."""
    package = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "exo_drake" / "numba"
    here = root / digest.hexdigest()[:16]
    if root.is_dir():
        others = sorted((p for p in root.iterdir() if p.is_dir() and p != here),
                        key=lambda p: p.stat().st_mtime, reverse=True)
        for old in others[3:]:
            shutil.rmtree(old, ignore_errors=True)
    return here


if numba is not None and not os.environ.get("NUMBA_CACHE_DIR"):
    numba.config.CACHE_DIR = str(kernel_cache_dir())

KERNELS: list = []
"""Every kernel defined so far."""


def as_array(x) -> np.ndarray:
    """``x`` as a float array (at least 1-D), or as the object array of Drake scalars it is:
    the form kernels take (numba's 0-d arrays do not mix with scalars)."""
    x = np.atleast_1d(np.asarray(x))
    return x if x.dtype == object else x.astype(float, copy=False)


def _all_float(args) -> bool:
    """True when no argument is an object array or a Drake scalar (the compiled path)."""
    for a in args:
        t = type(a)
        if t is np.ndarray:
            if a.dtype == object:
                return False
        elif not (t is float or t is int or t is bool or t is str or isinstance(a, np.generic)):
            return False
    return True


def kernel(fn):
    """Makes ``fn`` (positional parameters only) a kernel: compiled for floats, plain Python for
    Drake's AutoDiff and symbolic scalars, run quietly (NumPy raises spurious floating-point
    flags in object loops over symbolic expressions) (module docstring)."""
    names = list(inspect.signature(fn).parameters)
    args = ", ".join(names)
    compiled = numba.njit(cache=True, nogil=True)(fn) if numba is not None else fn
    # the dispatcher and numba's overload factory need fn's exact parameter names; inside
    # compiled code a kernel calls the other kernel's compiled dispatcher, whose disk cache
    # serves it, instead of compiling its source again in every caller (the fused update
    # kernel took 54 s to compile from cold that way on this machine)
    namespace = {"_all_float": _all_float, "compiled": compiled, "fn": fn, "np": np}
    exec(f"def {fn.__name__}({args}):\n"
         f"    if _all_float(({args},)):\n"
         f"        return compiled({args})\n"
         f"    with np.errstate(all='ignore'):\n"
         f"        return fn({args})\n"
         f"def factory({args}):\n"
         f"    def impl({args}):\n"
         f"        return compiled({args})\n"
         f"    return impl\n", namespace)
    dispatch = namespace[fn.__name__]
    dispatch.__doc__, dispatch.__module__ = fn.__doc__, fn.__module__
    dispatch.__qualname__, dispatch.__wrapped__ = fn.__qualname__, fn
    dispatch.compiled, dispatch.generic = (compiled if numba is not None else None), fn

    def quiet(*a):
        with np.errstate(all="ignore"):
            return fn(*a)

    def for_scalar(T):
        """The callable a ``LeafSystem_[T]`` should hold: the compiled kernel for float (no
        per-call type check), the quiet plain function for Drake's other scalar types."""
        if T is float:
            return compiled if numba is not None else fn
        return quiet
    dispatch.for_scalar = for_scalar
    if numba is not None:
        overload(dispatch)(namespace["factory"])
    KERNELS.append(dispatch)
    return dispatch


if numba is not None:
    # numba implementations of exo_drake.scalar's branch helpers: the float meaning of each
    @overload(scalar.select)
    def _select(condition, if_true, if_false):
        if isinstance(condition, numba.types.Boolean):          # single scalars
            return lambda condition, if_true, if_false: if_true if condition else if_false
        return lambda condition, if_true, if_false: np.where(condition, if_true, if_false)

    @overload(scalar.matvec)
    def _matvec(A, x):
        if x.ndim != 1:                       # a matrix product: BLAS
            return lambda A, x: A @ x

        def impl(A, x):
            out = np.zeros(A.shape[0])
            for i in range(A.shape[0]):
                total = 0.0
                for j in range(A.shape[1]):
                    total += A[i, j] * x[j]
                out[i] = total
            return out
        return impl

    @overload(scalar.row_dot)
    def _row_dot(A, i, x):
        def impl(A, i, x):
            total = 0.0
            for j in range(A.shape[1]):
                total += A[i, j] * x[j]
            return total
        return impl

    @overload(scalar.vecmat)
    def _vecmat(x, A):
        if x.ndim != 1:
            return lambda x, A: x @ A

        def impl(x, A):
            out = np.zeros(A.shape[1])
            for j in range(A.shape[0]):
                for i in range(A.shape[1]):
                    out[i] += x[j] * A[j, i]
            return out
        return impl

    @overload(scalar.result_array)
    def _result_array(shape, *inputs):
        return lambda shape, *inputs: np.empty(shape)

    @overload(scalar.greater)
    def _greater(a, b):
        return lambda a, b: a > b

    @overload(scalar.less)
    def _less(a, b):
        return lambda a, b: a < b

    @overload(scalar.greater_equal)
    def _greater_equal(a, b):
        return lambda a, b: a >= b

    @overload(scalar.less_equal)
    def _less_equal(a, b):
        return lambda a, b: a <= b

    @overload(scalar.clip)
    def _clip(x, low, high):
        return lambda x, low, high: np.minimum(np.maximum(x, low), high)

    @overload(scalar.positive_part)
    def _positive_part(x):
        return lambda x: np.maximum(x, 0.0)
