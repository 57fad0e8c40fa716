"""The generated step's cache key (``exo_drake.compiler.codegen.source_key``)."""

import importlib.util
import sys
from types import SimpleNamespace

from exo_drake.compiler.codegen import source_key


def _kernel_from(path, module_name):
    """A stand-in for a kernel whose plain function is ``f`` of the file ``path``, imported
    under ``module_name``."""
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    spec.loader.exec_module(module)
    return SimpleNamespace(generic=module.f)


def test_key_names_the_module_a_kernel_was_imported_as(tmp_path):
    # the failure this guards: numba's cached step imports each inlined kernel's module by
    # name to load, so a user's file at another path (another module name) must not share it
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "block.py").write_text("def f(x):\n    return 2.0 * x\n")
    source = "def update(x, u, c):\n    return f(x)\n"
    a = _kernel_from(tmp_path / "a" / "block.py", "user_loop_at_a")
    b = _kernel_from(tmp_path / "b" / "block.py", "user_loop_at_b")
    assert source_key(source, {"f": a}) != source_key(source, {"f": b})
    assert source_key(source, {"f": a}) == source_key(source, {"f": a})


def test_key_follows_an_edit_of_a_kernel_the_step_calls(tmp_path):
    path = tmp_path / "block.py"
    path.write_text("def f(x):\n    return 2.0 * x\n")
    source = "def update(x, u, c):\n    return f(x)\n"
    before = source_key(source, {"f": _kernel_from(path, "edited_block")})
    path.write_text("def f(x):\n    return 3.0 * x\n")
    assert source_key(source, {"f": _kernel_from(path, "edited_block")}) != before
