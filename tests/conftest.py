import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.symbolic import Evaluate, Expression, MakeVectorVariable


def check_scalar_conversion(system, inputs, outputs_to_check=None, atol=1e-9):
    """Converts ``system`` to AutoDiffXd and symbolic and checks every output agrees with double.

    ``inputs``: list of vectors, one per input port. Returns (double outputs, AutoDiff gradients
    with respect to the concatenated inputs) so a test can also check derivatives.
    """
    ad = system.ToAutoDiffXd()
    sym = system.ToSymbolic()
    ports = outputs_to_check or range(system.num_output_ports())
    c = system.CreateDefaultContext()
    c_ad = ad.CreateDefaultContext()
    c_sym = sym.CreateDefaultContext()
    sizes = [len(u) for u in inputs]
    flat = np.concatenate([np.asarray(u, float) for u in inputs]) if inputs else np.zeros(0)
    flat_ad = InitializeAutoDiff(flat).reshape(-1)
    variables = MakeVectorVariable(len(flat), "u")
    env = dict(zip(variables, flat))
    start = 0
    for i, n in enumerate(sizes):
        system.get_input_port(i).FixValue(c, flat[start:start + n])
        ad.get_input_port(i).FixValue(c_ad, flat_ad[start:start + n])
        sym.get_input_port(i).FixValue(c_sym, [Expression(v) for v in variables[start:start + n]])
        start += n
    values, grads = {}, {}
    for k in ports:
        y = system.get_output_port(k).Eval(c)
        y_ad = ad.get_output_port(k).Eval(c_ad)
        with np.errstate(all="ignore"):  # NumPy object loops over Expressions set FPE flags
            y_sym = sym.get_output_port(k).Eval(c_sym)
        np.testing.assert_allclose([v.value() for v in y_ad], y, atol=atol)
        np.testing.assert_allclose(Evaluate(y_sym, env).reshape(-1), y, atol=atol)
        values[k] = y
        grads[k] = ExtractGradient(y_ad)
    return values, grads


@pytest.fixture
def scalar_conversion():
    return check_scalar_conversion


@pytest.fixture(scope="session")
def warm_loops():
    """``warm_loops(scenario, forms=("compiled", "modular"))``: that scenario's loops in those
    forms compiled (or loaded from the disk cache) once per session, for a test that runs them
    under a wall-time bound, in-process or in a script: compiling from a cold cache would count
    against it (``exo_drake.studies.warm_up``). Every other test compiles just what it calls."""
    from exo_drake.studies.warm_up import FORMS, warm_kernels
    done = set()

    def warm(scenario, forms=FORMS):
        todo = tuple(f for f in forms if (scenario, f) not in done)
        if todo:
            warm_kernels((scenario,), forms=todo)
            done.update((scenario, f) for f in todo)
    return warm
