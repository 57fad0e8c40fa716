"""Where data files are found: the shipped scenarios by name, and a wheel that carries its data."""

import os
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import pytest

from exo_drake.models import MODELS_DIR, VARIANTS_DIR, packaged_configs, resolve_config

ROOT = Path(__file__).resolve().parent.parent


def test_every_shipped_scenario_and_variant_has_a_name():
    configs = packaged_configs()
    assert configs["upper_limb"].name == "upper_limb.yaml"
    assert configs["upper_limb_eq19"] == VARIANTS_DIR / "upper_limb_eq19.yaml"
    on_disk = {p.stem for p in (ROOT / "diagrams").rglob("*.yaml")}
    assert set(configs) == on_disk


def test_a_config_is_a_path_a_name_or_a_unique_suffix(tmp_path):
    own = tmp_path / "mine.yaml"
    assert resolve_config(own) == own                      # a path, even one not written yet
    assert resolve_config("lower_limb_overrange").name == "lower_limb_overrange.yaml"
    assert resolve_config("eq19") == VARIANTS_DIR / "upper_limb_eq19.yaml"
    with pytest.raises(ValueError, match=r"--config='nope'.*shipped: .*upper_limb_eq19"):
        resolve_config("nope")
    with pytest.raises(ValueError, match="ambiguous"):
        resolve_config("printed")                        # eta_printed, robust_printed, all_...


def test_the_checkout_reads_the_repositorys_folders():
    assert MODELS_DIR == ROOT / "models"


_FROM_AN_EMPTY_FOLDER = textwrap.dedent("""
    import exo_drake, pathlib
    from exo_drake.models import MODELS_DIR, resolve_config
    assert "site-packages" in exo_drake.__file__, exo_drake.__file__
    assert MODELS_DIR.is_dir() and "site-packages" in str(MODELS_DIR), MODELS_DIR
    from exo_drake.human.muscle import load_muscle_set
    from exo_drake.human.gait import load_normative_gait
    from exo_drake.params import load_yaml
    from exo_drake.experiments.lower_limb import (LowerLimbScenario, build_lower_limb,
                                                  initial_context)
    from exo_drake.simulation import simulate
    assert len(load_muscle_set().names) == 4
    assert len(load_normative_gait()[0]) > 10
    scenario = load_yaml(LowerLimbScenario, filename=resolve_config("lower_limb"))
    built = build_lower_limb(scenario, "impedance")
    result = simulate(built.diagram, 2e-3, context=initial_context(built, scenario))
    assert result.status == "ok", result.message
    assert not list(pathlib.Path(".").iterdir()), "wrote into the working folder"
    print("wheel ok", exo_drake.__version__)
""")


@pytest.mark.slow
def test_a_wheel_carries_its_data_and_runs_from_an_empty_folder(tmp_path):
    """Build the wheel, install it (no dependencies: they are this interpreter's) into a fresh
    venv and use it from an empty folder: the models, the gait table, the muscle set and the
    scenario YAMLs come from the installed package, not from the checkout."""
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels),
                    str(ROOT)], check=True, capture_output=True)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], check=True, capture_output=True, text=True)
    # This interpreter's dependencies, as a plain path: .pth files inside it (the checkout's
    # editable install among them) are not processed.
    Path(site.stdout.strip(), "dependencies.pth").write_text(sysconfig.get_paths()["purelib"])
    # --ignore-installed: an editable install of the checkout in this interpreter's
    # dependencies would otherwise count as "already satisfied" and the wheel never installs
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", "--ignore-installed", str(next(wheels.glob("*.whl")))],
                   check=True, capture_output=True)
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["EXO_DRAKE_NO_JIT"] = "1"             # the data are under test here, not the kernels
    run = subprocess.run([python, "-c", _FROM_AN_EMPTY_FOLDER], cwd=empty, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "wheel ok" in run.stdout
    command = venv / "bin" / "exo-drake"                 # the wheel's console script
    help_text = subprocess.run([command, "--help"], cwd=empty, env=env, capture_output=True,
                               text=True, timeout=120, check=True).stdout
    assert "upper-limb" in help_text and "upper_limb_eq19" in help_text
    bench = subprocess.run([command, "bench", "--out", "b"], cwd=empty, env=env,
                           capture_output=True, text=True, timeout=120)
    assert bench.returncode == 2 and "needs a clone" in bench.stderr


def test_the_wheel_lists_every_subpackage():
    """Every package folder of ``exo_drake`` is in pyproject's explicit package list (a
    subpackage missing there is missing from the wheel: ``exo_drake.compiler`` once was).
    ``tomllib`` is 3.11+; on 3.10 the test needs ``tomli`` and skips, saying so, without it."""
    try:
        import tomllib
    except ModuleNotFoundError:                          # Python 3.10
        tomllib = pytest.importorskip("tomli", reason="Python 3.10 without tomli reads no TOML")
    root = Path(__file__).resolve().parent.parent
    listed = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"])
    found = {".".join(p.parent.relative_to(root).parts)
             for p in (root / "exo_drake").rglob("__init__.py")}
    assert found <= listed, sorted(found - listed)
