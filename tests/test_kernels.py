"""Compiled kernels equal their own plain-Python source, and Drake scalars take the plain path."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from exo_drake.human.muscle import (
    MuscleSetParams,
    force_length_kernel,
    hill_arguments,
    hill_kernel,
    hill_muscle,
)
from exo_drake.human.muscle_control import excitation_constants, excitations_kernel
from exo_drake.kernels import KERNELS, kernel_cache_dir, numba, source_closure, source_hash

needs_numba = pytest.mark.skipif(numba is None, reason="numba not installed")


def _points(seed=0, n=25):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(0.0, 1.0, 4), rng.uniform([-0.5, 0.0], [1.5, 2.3])) for _ in range(n)]


@needs_numba
@pytest.mark.parametrize("continuous", [False, True])
def test_compiled_hill_equals_its_python_source(continuous):
    p = MuscleSetParams(force_length="continuous" if continuous else "paper")
    for a, q in _points():
        args = hill_arguments(a, q, p)
        for got, want in zip(hill_kernel.compiled(*args), hill_kernel.generic(*args)):
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12)


@needs_numba
def test_compiled_force_length_cuts_outside_the_fibre_range():
    l = np.array([0.3, 0.49, 0.5, 1.0, 1.5, 1.51, 2.0])
    np.testing.assert_allclose(force_length_kernel.compiled(l, False),
                               force_length_kernel.generic(l, False), atol=1e-15)
    outside = force_length_kernel.compiled(l, False)[:, [0, 1, 5, 6]]
    assert outside.ravel().tolist() == [0.0] * 8       # value and slope


@needs_numba
def test_compiled_excitations_equal_their_python_source():
    p = MuscleSetParams()
    consts = excitation_constants(p)
    rng = np.random.default_rng(3)
    for _, q in _points(1):
        demand, c = rng.uniform(-8.0, 8.0, 2), float(rng.uniform(0.0, 0.3))
        got = excitations_kernel.compiled(demand, c, q, *consts, -1.5, 2)
        want = excitations_kernel.generic(demand, c, q, *consts, -1.5, 2)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13)


def _law_args(rng):
    from exo_drake.control.adaptive import AdaptiveControllerParams, law_constants
    from exo_drake.control.rbf import GaussianBasis, corner_centres
    p = AdaptiveControllerParams()
    basis = GaussianBasis(corner_centres(8, 0.5), 1.0)
    basis_tau = GaussianBasis(corner_centres(6, 0.5), 1.0)
    signals = [rng.normal(size=2) for _ in range(6)]
    W = np.asfortranarray(rng.normal(size=(256, 2)) * 0.1)
    W_tau = np.asfortranarray(rng.normal(size=(64, 2)) * 0.1)
    return (*signals, W, W_tau, law_constants(p, basis, basis_tau))


def _matching_args(rng):
    q, v = rng.normal(size=2), rng.normal(size=2)
    return (q, v, rng.normal(size=6), rng.uniform(5, 50, 2), rng.uniform(1, 10, 2),
            rng.normal(size=2), rng.normal(size=2), np.array([0.47, 0.18]), -1.0,
            int(rng.integers(3)), bool(rng.integers(2)))


def _impedance_args(rng):
    from exo_drake.human.impedance import JointImpedanceParams, impedance_constants, \
        pair_matrices
    return (rng.normal(size=4) * 5, *impedance_constants(*pair_matrices(MuscleSetParams()),
                                                         JointImpedanceParams()))


def _deadzone_args(rng):
    from exo_drake.robot.actuators import DeadzoneParams, deadzone_constants
    return (rng.uniform(-3, 3, 2), *deadzone_constants(DeadzoneParams(smooth=bool(
        rng.integers(2)))))


def _kernel(path):
    import importlib
    module, name = path.rsplit(".", 1)
    return getattr(importlib.import_module(f"exo_drake.{module}"), name)


KERNEL_CASES = [
    ("control.adaptive.control_law_kernel", _law_args),
    ("control.reference_model.matching_kernel", _matching_args),
    ("human.impedance.joint_impedance_kernel", _impedance_args),
    ("robot.actuators.deadzone_kernel", _deadzone_args),
    ("human.semg.activation_kernel", lambda rng: (rng.uniform(-0.2, 1.2, 4), -1.5)),
    ("human.semg_source.raw_semg_kernel", lambda rng: (
        rng.uniform(-0.2, 1.2, 4), rng.normal(size=4), rng.normal(size=4),
        np.array([0.5, np.inf, 1.0, 2.0]))),
    ("human.muscle_control.activation_step_kernel",
     lambda rng: (rng.uniform(0, 1, 4), rng.uniform(0, 1, 4), 0.064, 0.020)),
]


@needs_numba
@pytest.mark.parametrize("path, make", KERNEL_CASES)
def test_every_compiled_kernel_equals_its_python_source(path, make):
    k = _kernel(path)
    rng = np.random.default_rng(7)
    for _ in range(10):
        args = make(rng)
        got, want = k.compiled(*args), k.generic(*args)
        for g, w in zip(*(x if isinstance(x, tuple) else (x,) for x in (got, want))):
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12)
        assert k.for_scalar(float) is k.compiled and k.for_scalar(object) is not k.compiled


def test_autodiff_takes_the_python_path_and_differentiates():
    """An AutoDiff activation goes through the plain source; its gradient matches a central
    difference of the (compiled) float path."""
    p = MuscleSetParams()
    a, q = np.array([0.3, 0.2, 0.5, 0.4]), np.array([0.4, 1.1])
    force = hill_muscle(InitializeAutoDiff(a).reshape(-1), q, p)["force"]
    grad = ExtractGradient(force)
    h = 1e-6
    fd = np.column_stack([(hill_muscle(a + h * e, q, p)["force"]
                           - hill_muscle(a - h * e, q, p)["force"]) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6)


def test_every_kernel_keeps_its_python_source():
    assert len(KERNELS) >= 4
    for k in KERNELS:
        assert callable(k.generic) and k.__doc__


def test_without_jit_the_same_numbers_come_out():
    code = ("import numpy as np; from exo_drake.human.muscle import hill_muscle, "
            "MuscleSetParams; print(repr(hill_muscle(np.full(4, 0.3), np.array([0.5, 1.2]), "
            "MuscleSetParams())['force'].tolist()))")
    env = dict(os.environ, EXO_DRAKE_NO_JIT="1")
    plain = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, check=True, timeout=120).stdout
    here = hill_muscle(np.full(4, 0.3), np.array([0.5, 1.2]), MuscleSetParams())["force"]
    np.testing.assert_allclose(eval(plain), here, rtol=1e-13)


TINY = {"__init__.py": "",
        "callee.py": "from exo_drake.kernels import kernel\n\n@kernel\ndef scale(x):\n"
                     "    return x * 2.0\n",
        "caller.py": "from exo_drake.kernels import kernel\nfrom tinypkg.callee import scale\n\n"
                     "@kernel\ndef shifted(x):\n    return scale(x) + 1.0\n",
        "other.py": "from exo_drake.kernels import kernel\n\n@kernel\ndef unrelated(x):\n"
                    "    return x - 1.0\n"}
"""A tiny package of kernels: ``caller.shifted`` calls ``callee.scale`` in another file."""


def _tiny_package(tmp_path) -> Path:
    package = tmp_path / "tinypkg"
    package.mkdir()
    for name, text in TINY.items():
        (package / name).write_text(text)
    return package


def test_a_kernels_source_closure_is_what_its_module_imports(tmp_path):
    package = _tiny_package(tmp_path)
    core = Path(source_closure.__code__.co_filename).parent
    closure = source_closure(package / "caller.py")
    assert [p for p in closure if p.parent == package] == [package / "callee.py",
                                                            package / "caller.py"]
    assert {core / "kernels.py", core / "scalar.py"} <= set(closure)
    before = source_hash(package / "caller.py")
    (package / "other.py").write_text(TINY["other.py"] + "# edited\n")
    assert source_hash(package / "caller.py") == before
    (package / "callee.py").write_text(TINY["callee.py"] + "# edited\n")
    assert source_hash(package / "caller.py") != before


def _compiling_env(cache, *paths) -> dict:
    """This environment with JIT on, ``NUMBA_CACHE_DIR=cache`` and ``paths`` and the checkout
    under test on the Python path."""
    env = {k: v for k, v in os.environ.items() if k != "EXO_DRAKE_NO_JIT"}
    here = Path(source_closure.__code__.co_filename).parent.parent
    env.update(NUMBA_CACHE_DIR=str(cache), PYTHONPATH=os.pathsep.join(map(str, [*paths, here])))
    return env


def test_the_cache_directory_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert kernel_cache_dir() == tmp_path / "exo_drake" / "numba"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert kernel_cache_dir() == tmp_path / "mine"


@needs_numba
def test_a_caller_recompiles_when_its_callee_in_another_file_changes_and_only_then(tmp_path):
    """Each step a fresh process, as a test or a worker: numba alone would load ``shifted``
    compiled with the old ``scale`` (its own file did not change)."""
    package = _tiny_package(tmp_path)
    cache = tmp_path / "cache"
    env = _compiling_env(cache, tmp_path)
    code = ("import json; from tinypkg.caller import shifted; y = shifted(1.5); "
            "s = shifted.compiled.stats; print(json.dumps([y, sum(s.cache_hits.values()), "
            "sum(s.cache_misses.values()), s.cache_path]))")

    def run():
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True, timeout=120).stdout
        value, hits, misses, path = json.loads(out)
        assert Path(path).parent == cache / "tinypkg.caller"
        return value, hits, misses
    assert run() == (4.0, 0, 1)                      # compiled and saved
    (package / "callee.py").write_text(TINY["callee.py"].replace("2.0", "3.0"))
    assert run() == (5.5, 0, 1)                      # the new callee: compiled again
    (package / "other.py").write_text(TINY["other.py"].replace("1.0", "2.0"))
    assert run() == (5.5, 1, 0)                      # loaded: nothing it sees changed


@needs_numba
def test_an_unwritable_cache_is_named_and_kernels_compile_uncached(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code = ("from exo_drake.rk3 import rk3_attempt; print(rk3_attempt(0.1, 0.2, 1.0), "
            "type(rk3_attempt.compiled._cache).__name__)")
    r = subprocess.run([sys.executable, "-c", code], env=_compiling_env(blocker / "cache"),
                       capture_output=True, text=True, check=True, timeout=120)
    assert r.stdout.split() == ["(0.1,", "True)", "NullCache"]
    assert f"the cache directory {blocker / 'cache'} is not writable" in r.stderr


def test_tuples_of_floats_take_the_compiled_path():
    """Grouped constants (tuples, nested too) of floats and float arrays select the compiled
    kernel; a Drake scalar or object array inside one selects the plain source."""
    from pydrake.autodiffutils import AutoDiffXd

    from exo_drake.kernels import _all_float
    floats = (np.zeros(2), (1.0, 2, True, (np.ones((2, 2)), np.int64(3))))
    assert _all_float(floats)
    assert not _all_float((np.zeros(2), (1.0, (np.array([AutoDiffXd(1.0)]),))))
    assert not _all_float(((AutoDiffXd(1.0),),))
