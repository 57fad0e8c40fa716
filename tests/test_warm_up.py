import pytest

from exo_drake.control.fuzzy import mamdani_kernel
from exo_drake.kernels import numba
from exo_drake.studies.warm_up import warm_kernels


def test_warm_up_compiles_the_kernels_a_loop_uses():
    assert warm_kernels(("lower_limb",)) > 0.0
    if numba is not None:
        assert mamdani_kernel.compiled.signatures


def test_unknown_scenario_is_named():
    with pytest.raises(ValueError, match=r"unknown \['arm'\]"):
        warm_kernels(("arm",))
