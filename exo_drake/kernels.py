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
a test) loads it instead of compiling again, and a kernel compiles only when first called. A
compiled kernel holds the compiled code of the kernels it calls and the module globals it read,
so it is stale as soon as any source its module can see changes, in whichever file; numba itself
checks only the kernel's own file. So each kernel module's code lives in
``<kernel_cache_dir()>/<module>/<hash>``, the hash of its ``source_closure``: its own source and,
transitively, the package modules it imports, with this module (the helpers' numba versions).
An edit of a file recompiles the kernels of its module and of the modules that import it,
directly or not, when they are next called; every other kernel goes on loading from the cache.
A kernel defined outside a source file (``python -c``, a notebook) is not cached.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import inspect
import os
import shutil
import tempfile
import warnings
from pathlib import Path

import numpy as np

from exo_drake import scalar

try:
    if os.environ.get("EXO_DRAKE_NO_JIT"):
        raise ImportError("EXO_DRAKE_NO_JIT is set")
    import numba
    from numba.core import caching
    from numba.extending import overload
except ImportError:  # plain Python everywhere
    numba = None

ERROR_MODEL = "numpy"
"""numba's error model of every compiled kernel and generated step: a float division by zero
gives inf or NaN, as NumPy and the AutoDiff and symbolic path do, instead of a Python
``ZeroDivisionError`` (a run that divides by zero then ends ``diverged`` on its non-finite
state). The same floats otherwise; without the check before each division the excitation
split runs about 20 % faster."""

KEPT_VERSIONS = 3
"""Cache directories of older sources kept per module (another checkout may be using them)."""


def kernel_cache_dir() -> Path:
    """The root of the compiled kernels' disk cache: ``NUMBA_CACHE_DIR`` when set, else
    ``$XDG_CACHE_HOME/exo_drake/numba`` (default ``~/.cache``)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "exo_drake" / "numba"


@functools.lru_cache(maxsize=None)
def module_name(path: Path) -> tuple[str, Path]:
    """(dotted module name, the directory its top-level package is in) of the source file
    ``path``: ``exo_drake.robot.actuators`` for ``.../exo_drake/robot/actuators.py``."""
    parts = [] if path.name == "__init__.py" else [path.stem]
    folder = path.parent
    while (folder / "__init__.py").is_file():
        parts.insert(0, folder.name)
        folder = folder.parent
    return ".".join(parts), folder


def _statements(body):
    """Every statement of ``body``, nested ones included (an import is a statement)."""
    for node in body:
        yield node
        for field in ("body", "orelse", "finalbody", "handlers", "cases"):
            yield from _statements(getattr(node, field, ()))


@functools.lru_cache(maxsize=None)
def _source_facts(path: Path, mtime_ns: int, size: int) -> tuple[bytes, frozenset]:
    """(SHA-256 of the file ``path``, the files of its own top-level package it imports,
    anywhere in its source); memoised per version of the file (its mtime and size)."""
    source = path.read_bytes()
    name, base = module_name(path)
    top = name.split(".")[0]
    package = name.split(".")[:-1] if path.name != "__init__.py" else name.split(".")
    imported = set()
    for node in _statements(ast.parse(source, str(path)).body):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            start = package[:len(package) - node.level + 1] if node.level else []
            module = ".".join(start + ([node.module] if node.module else []))
            names = [module] + [f"{module}.{a.name}" for a in node.names]  # x.y may be a module
        else:
            continue
        for dotted in names:
            if dotted.split(".")[0] != top:
                continue
            stem = base.joinpath(*dotted.split("."))
            imported.update(f for f in (stem.with_suffix(".py"), stem / "__init__.py")
                            if f.is_file())
    return hashlib.sha256(source).digest(), frozenset(imported)


def _facts(path: Path) -> tuple[bytes, frozenset]:
    """``_source_facts`` of the file ``path`` as it is now."""
    st = path.stat()
    return _source_facts(path, st.st_mtime_ns, st.st_size)


def source_closure(path) -> list[Path]:
    """The source files a kernel defined in the file ``path`` can see, sorted: that file, the
    modules of its top-level package it imports (``from a import b`` counts ``a`` and, when it
    is a module, ``a.b``; a parent package's ``__init__`` only when imported by name), theirs,
    and so on, and the same for this module (the numba versions of the scalar helpers are
    compiled into every kernel)."""
    todo, seen = [Path(path).resolve(), Path(__file__).resolve()], set()
    while todo:
        p = todo.pop()
        if p not in seen:
            seen.add(p)
            todo.extend(_facts(p)[1])
    return sorted(seen)


def source_hash(path) -> str:
    """The hex SHA-256 of the module names and contents of ``source_closure(path)``: equal in
    every checkout with the same sources, different after an edit of any of them."""
    digest = hashlib.sha256()
    for p in source_closure(path):
        digest.update(module_name(p)[0].encode() + b"\0" + _facts(p)[0])
    return digest.hexdigest()


def _prune(module_dir: Path, keep: Path) -> None:
    """Removes all but the ``KEPT_VERSIONS`` most recently written directories of
    ``module_dir`` other than ``keep``."""
    def written(p):
        try:
            return p.stat().st_mtime
        except OSError:     # removed meanwhile by another process
            return 0.0
    others = [p for p in module_dir.iterdir() if p.is_dir() and p != keep]
    for old in sorted(others, key=written, reverse=True)[KEPT_VERSIONS:]:
        shutil.rmtree(old, ignore_errors=True)


@functools.lru_cache(maxsize=None)
def _cache_writable() -> bool:
    """Whether compiled kernels can be cached in ``kernel_cache_dir()``; warns once when not
    (each process then compiles what it calls)."""
    root = kernel_cache_dir()
    try:
        root.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=root).close()
    except OSError as err:
        warnings.warn(f"compiled kernels are not cached: the cache directory {root} is not "
                      f"writable ({err}); set NUMBA_CACHE_DIR or XDG_CACHE_HOME to a writable "
                      "directory", stacklevel=3)
        return False
    return True


_KERNEL_FUNCTIONS: set = set()
"""The plain functions compiled as kernels: the ones ``SourceClosureLocator`` places."""

if numba is not None:
    class SourceClosureLocator(caching._CacheLocator):
        """Numba's cache locator for kernels: ``<kernel_cache_dir()>/<module>/<first 16 hex of
        the stamp>``, the stamp (which numba checks before loading) the hash of ``source_hash``
        and the function's module name (module docstring). Older directories of the module
        beyond ``KEPT_VERSIONS`` go."""

        def __init__(self, py_func, py_file):
            path = Path(py_file).resolve()
            # numba's cached data name the function's module, and import it to load: the same
            # file imported under another name (a user's file by another path) is another entry
            self._stamp = hashlib.sha1(f"{source_hash(path)}\0{py_func.__module__}".encode()
                                       ).hexdigest()
            module_dir = kernel_cache_dir() / module_name(path)[0]
            self._path = module_dir / self._stamp[:16]
            self._lineno = py_func.__code__.co_firstlineno
            if module_dir.is_dir():
                _prune(module_dir, self._path)

        def get_cache_path(self):
            return str(self._path)

        def get_source_stamp(self):
            return self._stamp

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            if py_func not in _KERNEL_FUNCTIONS:
                return None                  # not a kernel: numba's own locators
            self = cls(py_func, py_file)
            self.ensure_cache_path()
            return self

    # ahead of numba's own locators (the class is ``_CacheImpl`` in older numba)
    (getattr(caching, "CacheImpl", None) or caching._CacheImpl)._locator_classes.insert(
        0, SourceClosureLocator)

KERNELS: list = []
"""Every kernel defined so far."""


def as_array(x) -> np.ndarray:
    """``x`` as a float array (at least 1-D), or as the object array of Drake scalars it is:
    the form kernels take (numba's 0-d arrays do not mix with scalars)."""
    x = np.atleast_1d(np.asarray(x))
    return x if x.dtype == object else x.astype(float, copy=False)


def _all_float(args) -> bool:
    """True when no argument is an object array or a Drake scalar (the compiled path); a
    tuple argument (a kernel's grouped constants) is looked into."""
    for a in args:
        t = type(a)
        if t is np.ndarray:
            if a.dtype == object:
                return False
        elif t is tuple:
            if not _all_float(a):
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
    if numba is not None:
        _KERNEL_FUNCTIONS.add(fn)
        cache = os.path.isfile(inspect.getfile(fn)) and _cache_writable()
        compiled = numba.njit(cache=cache, nogil=True, error_model=ERROR_MODEL)(fn)
    else:
        compiled = fn
    # the dispatcher and numba's overload factory need fn's exact parameter names; inside
    # compiled code a kernel calls the other kernel's compiled dispatcher, whose disk cache
    # serves it, instead of compiling its source again in every caller (the fused update
    # kernel took 54 s to compile from cold that way on this machine)
    # (the overload's implementation is named after the kernel and lives in the kernel's
    # module: numba names compiled code by module, qualified name and argument types, so two
    # kernels' implementations of one name and types could link to each other's cached code)
    namespace = {"_all_float": _all_float, "compiled": compiled, "fn": fn, "np": np,
                 "__name__": fn.__module__}
    exec(f"def {fn.__name__}({args}):\n"
         f"    if _all_float(({args},)):\n"
         f"        return compiled({args})\n"
         f"    with np.errstate(all='ignore'):\n"
         f"        return fn({args})\n"
         f"def factory({args}):\n"
         f"    def {fn.__name__}_overload({args}):\n"
         f"        return compiled({args})\n"
         f"    return {fn.__name__}_overload\n", namespace)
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



def double_only(reason: str):
    """Decorator of a kernel ``k`` (above ``@kernel``): ``k`` refuses Drake's other scalar types
    where a block declares it (``exo_drake.block`` takes ``k.for_scalar(T)`` for its
    ``LeafSystem_[T]``), so the block's ``ToAutoDiffXd`` and ``ToSymbolic`` raise ValueError
    naming ``k`` and ``reason`` instead of failing inside the kernel at its first evaluation."""
    def mark(k):
        of_scalar = k.for_scalar

        def for_scalar(T):
            if T is not float:
                raise ValueError(f"{k.__name__}: {reason}")
            return of_scalar(T)
        k.for_scalar = for_scalar
        return k
    return mark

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

    @overload(scalar.table_entry)
    def _table_entry(table, k):
        return lambda table, k: table[min(max(int(k), 0), table.shape[0] - 1)]

    @overload(scalar.positive_part)
    def _positive_part(x):
        return lambda x: np.maximum(x, 0.0)
