import pytest

from exo_drake.control.variable_impedance import leg_controller_kernel
from exo_drake.kernels import numba
from exo_drake.studies.warm_up import warm_kernels


def test_warm_up_compiles_the_kernels_a_loop_uses():
    """The controller update the modular leg loops call is compiled (or loaded from the disk
    cache) afterwards. Not a kernel only other kernels call, such as the Mamdani inference: with
    a warm cache its callers load with it linked in, and its own dispatcher never compiles."""
    assert warm_kernels(("lower_limb",), forms=("modular",)) > 0.0
    if numba is not None:
        assert leg_controller_kernel.compiled.signatures


@pytest.mark.parametrize("kw, match", [({"scenarios": ("arm",)}, r"unknown \['arm'\]"),
                                       ({"forms": ("fast",)}, r"forms=\('fast',\)"),
                                       ({"forms": "modular"}, r"forms='modular'")])
def test_unknown_scenario_or_form_is_named(kw, match):
    with pytest.raises(ValueError, match=match):
        warm_kernels(**kw)


def test_any_loop_reference_is_warmed():
    """A user's loop by its file reference: its diagram compiled and run once, both forms."""
    from pathlib import Path
    user = Path(__file__).resolve().parent.parent / "examples" / "user_loop.py"
    assert warm_kernels((f"{user}:LOOP",)) > 0.0
