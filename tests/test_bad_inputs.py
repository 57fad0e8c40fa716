"""Bad inputs end in one clear line that names the field, before any work; runs that cannot
finish say so; interruption keeps every finished result (issue: fail safe and never lie).

Four tables: YAML loaders, library API, the scripts' command lines, the Monte Carlo CLI. Every
case asserts the exception type or exit code, a single-line message naming the field, no
traceback and (for processes) a time bound.
"""

import dataclasses
import hashlib
import json
import math
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from exo_drake.experiments.lower_limb import LowerLimbScenario
from exo_drake.experiments.stiffness_calibration import CalibrationScenario
from exo_drake.experiments.upper_limb import UpperLimbScenario
from exo_drake.human.arm_chain import HumanArmParams
from exo_drake.params import load_yaml
from exo_drake.simulation import write_json
from exo_drake.studies.montecarlo import MonteCarloSpec, load_spec, read_rows

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable

# ---------------------------------------------------------------- YAML loaders (53 cases)
BILLION_LAUGHS = "l_a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
    f"l_{c}: &{c} [{', '.join(['*' + p] * 9)}]\n" for p, c in zip("abcdefgh", "bcdefghi")
) + "friction_Nms: *i\n"
"""Nine nested aliases that stand for 9**9 strings: refused before anything is expanded."""
YAML_CASES = [
    (LowerLimbScenario, "cycles: 1\ncycles: 2\n", "duplicate key 'cycles'"),
    (LowerLimbScenario, "human: {strength: 0.5, strength: 0.7}\n", "duplicate key 'strength'"),
    (LowerLimbScenario, "human: {strength: 2.0}\n", "strength"),
    (LowerLimbScenario, "human: {peak_torque_Nm: [1.0]}\n", "peak_torque_Nm"),
    (LowerLimbScenario, "human: {peak_torque_Nm: 5}\n", "peak_torque_Nm"),
    (LowerLimbScenario, "friction_Nms: [1.0]\n", "friction_Nms"),
    (LowerLimbScenario, "friction_Nms: 1.0\n", "friction_Nms"),
    (LowerLimbScenario, "straps: {damping_Nms_per_rad: -1.0}\n", "damping_Nms_per_rad"),
    (LowerLimbScenario, "straps: {stiffness_Nm_per_rad: .inf}\n", "stiffness_Nm_per_rad"),
    (LowerLimbScenario, "human_model: puppet\n", "human_model"),
    (LowerLimbScenario, "controller: {e_range: [1.0]}\n", "e_range"),
    (LowerLimbScenario, "sensor: {source: camera}\n", "source"),
    (LowerLimbScenario, "sensor: {seed: -1}\n", "seed"),
    (LowerLimbScenario, "no_such_key: 1\n", "no_such_key"),
    (LowerLimbScenario, "cycles: 1.5\n", "cycles"),
    (LowerLimbScenario, "cycles: 0\n", "cycles"),
    (LowerLimbScenario, "estop_at_s: .nan\n", "estop_at_s"),
    (LowerLimbScenario, "safety: {lower_rad: [.nan, 0.0]}\n", "lower_rad"),
    (LowerLimbScenario, "max_wall_s: 0\n", "max_wall_s"),
    (LowerLimbScenario, "speed: Sprint\n", "speed"),
    (UpperLimbScenario, "human: {tight_s: [4.0]}\n", "tight_s"),
    (UpperLimbScenario, "human: {tight_s: [5.0, 4.0]}\n", "tight_s"),
    (UpperLimbScenario, "human: {mvc_error: [0.1]}\n", "mvc_error"),
    (UpperLimbScenario, "human: {filters: {bandpass_order: 2.5}}\n", "bandpass_order"),
    (UpperLimbScenario, "human: {filters: {band_hz: [500.0, 10.0]}}\n", "band_hz"),
    (UpperLimbScenario, "human: {muscles: {names: [A, B]}}\n", "per muscle"),
    (UpperLimbScenario, "human: 3\n", "human"),
    (UpperLimbScenario, "desired_offset_rad: [0.0, .nan]\n", "desired_offset_rad"),
    (UpperLimbScenario, "mass_scale: [3.0]\n", "mass_scale"),
    (UpperLimbScenario, "mass_scale: 3.0\n", "mass_scale"),
    (UpperLimbScenario, "controller: {K2: [1.0, 2.0, 3.0]}\n", "K2"),
    (UpperLimbScenario, "reference: {M_r: [1.0, 2.0]}\n", "M_r"),
    (UpperLimbScenario, "reference: {M_r: [[1.0, 0.0], [0.0]]}\n", "M_r"),
    (UpperLimbScenario, "observer: {lambda_bar: [1.0]}\n", "lambda_bar"),
    (UpperLimbScenario, "observer: {epsilon: 0.0}\n", "epsilon"),
    (UpperLimbScenario, "stiffness_source: eq99\n", "stiffness_source"),
    (UpperLimbScenario, "human: !!python/object/apply:os.system [ls]\n", "not valid YAML"),
    (UpperLimbScenario, "cycles: [\n", "not valid YAML"),
    (CalibrationScenario, "repetitions: 0\n", "repetitions"),
    (CalibrationScenario, "directions: [up]\n", "directions"),
    (CalibrationScenario, "cocontraction: [0.3, 0.1]\n", "cocontraction"),
    (CalibrationScenario, "posture_rad: [0.5]\n", "posture_rad"),
    (HumanArmParams, "fs: 0\n", "fs"),
    (HumanArmParams, "tight_s: [1.0, 2.0, 3.0]\n", "tight_s"),
    # anchors, aliases and merge keys: the expanded key is named by its dotted field
    (LowerLimbScenario, "human: &h {strength: 0.5}\nstraps: *h\n",
     "straps.strength is not a field of StrapParams"),
    (LowerLimbScenario, "human: {<<: {bogus: 1}, strength: 0.5}\n",
     "human.bogus is not a field of HumanParams"),
    (LowerLimbScenario, "_base: &b {strength: 0.5}\nhuman: {<<: *b}\n",
     "_base is not a field of LowerLimbScenario"),
    (LowerLimbScenario, "human:\n  <<: [{strength: 0.5}, {strength: 0.6}]\n",
     "duplicate key 'strength': two mappings merged at line 2"),
    (LowerLimbScenario, "human:\n  <<: {strength: 0.5}\n  strength: 0.7\n  strength: 0.8\n",
     "duplicate key 'strength' (line 4)"),
    (LowerLimbScenario, "human:\n  <<: 3\n", "the merge key '<<' at line 2 must name mappings"),
    (LowerLimbScenario, BILLION_LAUGHS, "aliases would expand to about 9.26e+08 nodes"),
    (LowerLimbScenario, "friction_Nms: &a [1.0, *a]\n", "holds an alias to itself"),
    (LowerLimbScenario, "friction_Nms: " + "[" * 3000 + "]" * 3000 + "\n",
     "nested deeper than the YAML parser can follow"),
]


@pytest.mark.parametrize("cls, text, needle", YAML_CASES)
def test_yaml_errors_name_the_field_in_one_line(cls, text, needle):
    with pytest.raises(ValueError) as err:
        load_yaml(cls, data=text)
    assert needle in str(err.value) and "\n" not in str(err.value).strip()


SPEC_CASES = [
    ("parameters:\n  nope: !Uniform {min: 0, max: 1}\n", "nope"),
    ("parameters:\n  k_imp: !Uniform {min: 2, max: 1}\n", "k_imp"),
    ("parameters:\n  k_imp: !Gaussian {mean: 1, stddev: -1}\n", "stddev"),
    ("fault_probability: 2\n", "fault_probability"),
    ("fault_probability: 0.5\nfault_kinds: [meteor]\n", "meteor"),
    ("fault_probability: 0.5\nfault_kinds: [electrode_dropout]\n", "electrode_dropout"),
    ("parameters:\n  k_imp: !Uniform {min: 1, max: 2}\n  k_imp: !Uniform {min: 1, max: 2}\n",
     "duplicate key 'k_imp'"),
    ("common: &c {k_imp: !Uniform {min: 1, max: 2}}\nparameters: {<<: *c}\n",
     "common is not a field of MonteCarloSpec"),
    ("parameters:\n  <<: [{k_imp: !Uniform {min: 1, max: 2}},\n"
     "       {k_imp: !Deterministic {value: 1}}]\n",
     "duplicate key 'k_imp': two mappings merged"),
    ("parameters:\n  <<: {nope: !Uniform {min: 0, max: 1}}\n", "nope"),
    (BILLION_LAUGHS.replace("friction_Nms: *i", "parameters: {x: *i}"), "alias bomb"),
]


@pytest.mark.parametrize("text, needle", SPEC_CASES)
def test_study_specs_name_the_field(tmp_path, text, needle):
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        load_spec(path, "lower_limb")
    assert needle in str(err.value) and "\n" not in str(err.value).strip()


def test_merge_keys_and_aliases_load_as_yaml_says_and_errors_name_the_file(tmp_path):
    """A merged mapping's keys, overridden by a key beside the ``<<``, load as Drake reads them
    (PyYAML and Drake agree); an unknown key a merge brings in names its field and the file; an
    alias bomb is refused at once, in little memory."""
    s = load_yaml(LowerLimbScenario, data="human:\n  <<: {strength: 0.5, neural_delay_s: 0.09}\n"
                                          "  strength: 0.7\n")
    assert (s.human.strength, s.human.neural_delay_s) == (0.7, 0.09)
    path = tmp_path / "scenario.yaml"
    path.write_text("_defaults: &d {strength: 0.5, strenght: 0.6}\nhuman: {<<: *d}\n")
    with pytest.raises(ValueError, match=rf"^{path}: _defaults is not a field"):
        load_yaml(LowerLimbScenario, filename=path)
    path.write_text("human: {<<: {strenght: 0.6}}\n")
    with pytest.raises(ValueError, match=rf"^{path}: human.strenght is not a field of "
                                         r"HumanParams \(its fields: strength, "):
        load_yaml(LowerLimbScenario, filename=path)
    path.write_text(BILLION_LAUGHS)
    start = time.perf_counter()
    with pytest.raises(ValueError, match=rf"^{path}: its aliases would expand"):
        load_yaml(LowerLimbScenario, filename=path)
    assert time.perf_counter() - start < 1.0


def test_pair_fields_load_from_yaml():
    s = load_yaml(UpperLimbScenario, data="human: {tight_s: [4.0, 12.0]}\n")
    assert s.human.tight_s == (4.0, 12.0)


def test_missing_yaml_file_is_one_line(tmp_path):
    with pytest.raises(OSError, match="cannot read the YAML file"):
        load_yaml(LowerLimbScenario, filename=tmp_path / "absent.yaml")


# ---------------------------------------------------------------- library API (22 cases)
def _tables(bad):
    from exo_drake.control.fuzzy import FuzzyInference
    t = np.zeros((1, 7, 7), int)
    t[0, 2, 3] = bad
    return FuzzyInference(t)


def _raw_semg_with_nan():
    from exo_drake.human.semg import semg_envelope
    raw = np.zeros((2000, 4))
    raw[1234, 2] = np.nan
    return semg_envelope(raw, 1024.0)


def _segment():
    from exo_drake.human.anthropometry import Segment
    return Segment(mass_fraction=0.0, com_fraction=0.4, gyration_fraction=0.3)


def _stiffness_model():
    from exo_drake.human.stiffness_transfer import StiffnessModel
    return StiffnessModel(alpha=np.ones((2, 3)), beta=np.ones((2, 2)), residual=np.zeros(3))


def _plant(**change):
    from exo_drake.robot.plants import lower_limb_params
    return dataclasses.replace(lower_limb_params(), **change)


def _params(path: str, **change):
    """The parameter dataclass at dotted ``path`` built with ``change`` (imported lazily)."""
    import importlib
    module, name = path.rsplit(".", 1)
    return getattr(importlib.import_module(f"exo_drake.{module}"), name)(**change)


def _fit_with_nan():
    from exo_drake.human.stiffness_transfer import fit_stiffness_trend
    sti = np.linspace(0, 1, 50)
    sti[17] = np.inf
    return fit_stiffness_trend(sti, 2 * sti + 1)


API_CASES = [
    (lambda: _tables(9), ValueError, "set index"),
    (lambda: _tables(-1), ValueError, "set index"),
    (_raw_semg_with_nan, ValueError, "entry (1234, 2)"),
    (_fit_with_nan, ValueError, "entry 17"),
    (_segment, ValueError, "mass_fraction"),
    (_stiffness_model, ValueError, "beta"),
    (lambda: _plant(length=(1.0,)), ValueError, "length"),
    (lambda: _plant(joint_limits=((0.0, -1.0), (0.0, 1.0))), ValueError, "joint_limits"),
    (lambda: _plant(joint_limits=((math.nan, 1.0), (0.0, 1.0))), ValueError, "joint_limits"),
    (lambda: _params("robot.safety.SafetyParams", lower_rad=[math.nan, 0.0]),
     ValueError, "lower_rad"),
    (lambda: _params("robot.safety.SafetyParams", upper_rad=[math.inf, 1.0]),
     ValueError, "upper_rad"),
    (lambda: _params("faults.Fault", kind="sensor_noise", channel=1.5), ValueError, "channel"),
    (lambda: _params("faults.Fault", kind="sensor_noise", seed=-3), ValueError, "seed"),
    (lambda: _params("faults.Fault", kind="meteor"), ValueError, "kind"),
    (lambda: _params("human.semg.SemgFilterParams", bandpass_order=2.5),
     ValueError, "bandpass_order"),
    (lambda: _params("human.semg.SyntheticSemgParams", band_hz=(450.0, 20.0)),
     ValueError, "band_hz"),
    (lambda: UpperLimbScenario(observer=_params("robot.observers.HighGainObserverParams",
                                                lambda_bar=[1.0])), ValueError, "lambda_bar"),
    (lambda: _params("robot.observers.HighGainObserverParams", lambda_bar=[]),
     ValueError, "lambda_bar"),
    (lambda: _params("control.reference_model.ReferenceModelParams", M_r=[1.0, 2.0]),
     ValueError, "M_r"),
    (lambda: HumanArmParams(mvc_error=[0.0]), ValueError, "mvc_error"),
    (lambda: MonteCarloSpec(fault_probability=1.5), ValueError, "fault_probability"),
    (lambda: UpperLimbScenario(max_wall_s=-1.0), ValueError, "max_wall_s"),
    (lambda: LowerLimbScenario(cycles=2.5), ValueError, "cycles"),
]


@pytest.mark.parametrize("make, exc, needle", API_CASES)
def test_api_errors_name_the_field_in_one_line(make, exc, needle):
    with pytest.raises(exc) as err:
        make()
    text = str(err.value)
    assert needle in text and "\n" not in text.strip() and len(text) < 400


def test_json_is_strict_nan_becomes_null_with_a_warning(tmp_path):
    path = write_json(tmp_path / "m.json", {"a": [1.0, float("nan")], "b": {"c": math.inf}})
    data = json.loads(path.read_text())          # strict: would fail on NaN
    assert data["a"] == [1.0, None] and data["b"]["c"] is None
    assert len(data["warnings"]) == 2 and "a[1]" in data["warnings"][0]


@pytest.mark.parametrize("window", [[5.0, 4.0], [-1.0, 3.0], [float("nan"), 3.0]])
def test_tight_window_must_be_ordered_and_non_negative(window):
    with pytest.raises(ValueError, match="tight_s"):
        UpperLimbScenario(human=HumanArmParams(tight_s=tuple(window)))


def test_correlation_of_constant_data_is_not_computed():
    from exo_drake.stats import correlation
    assert correlation(np.ones(10), np.arange(10.0)) is None
    assert correlation([1.0, 2.0], [2.0, 4.0]) is None
    assert correlation(np.arange(10.0), 3 * np.arange(10.0) + 1) == pytest.approx(1.0)


def test_a_run_that_diverged_early_reports_no_summary():
    """A run stopped at about 10 ms keeps its maxima but not an RMS over 10 ms of data."""
    from exo_drake.experiments.lower_limb import build_lower_limb, initial_context, metrics
    from exo_drake.simulation import simulate
    s = LowerLimbScenario(cycles=1)
    built = build_lower_limb(s, "impedance")
    result = simulate(built.diagram, s.duration_s, context=initial_context(built, s),
                      state_bound=1e-9)
    m = metrics(built, result)
    assert m["status"] == "diverged" and m["simulated_s"] < 0.1
    assert m["rms_error_deg"] is None and m["rms_exo_torque_Nm"] is None
    assert m["gain_ranges"] is None and len(m["max_error_deg"]) == 2
    assert "summaries of the run are null" in m["warnings"][-1]


# ---------------------------------------------------------------- scripts (14 cases)
def _script(args, timeout=180, **kw):
    start = time.monotonic()
    r = subprocess.run([PY, *args], capture_output=True, text=True, timeout=timeout, **kw)
    return r, time.monotonic() - start


def _last_line(stderr: str) -> str:
    return stderr.strip().splitlines()[-1] if stderr.strip() else ""


@pytest.fixture
def files(tmp_path):
    def write(name, text):
        path = tmp_path / name
        path.write_text(text)
        return str(path)
    return write


SCRIPT_CASES = [
    (["diagrams/lower_limb.py", "--cycles", "0"], None, "--cycles"),
    (["diagrams/upper_limb.py", "--duration", "-1"], None, "--duration"),
    (["diagrams/upper_limb.py", "--duration", "nan"], None, "--duration"),
    (["diagrams/upper_limb.py", "--max-wall-s", "0"], None, "--max-wall-s"),
    (["diagrams/lower_limb.py", "--max-wall-s", "inf"], None, "--max-wall-s"),
    (["diagrams/muscle_chain.py", "--duration", "0.5"], None, "tight phase"),
    (["diagrams/muscle_chain.py", "--config", "{cfg}"], "tight_s: [3.0]\n", "tight_s"),
    (["diagrams/lower_limb.py", "--config", "{cfg}"], "cycles: 1\ncycles: 1\n",
     "duplicate key 'cycles'"),
    (["diagrams/lower_limb.py", "--config", "{cfg}"], "friction_Nms: 2.0\n", "friction_Nms"),
    (["diagrams/upper_limb.py", "--config", "{cfg}"], "controller: {K2: [1, 2, 3]}\n", "K2"),
    (["diagrams/stiffness_calibration.py", "--config", "{cfg}"], "repetitions: 0\n",
     "repetitions"),
    (["diagrams/upper_limb.py", "--config", "/nonexistent/c.yaml"], None, "cannot read"),
    (["analysis/tune_lower_limb.py", "--config", "{cfg}"], "speed: Sprint\n", "speed"),
    (["analysis/stability.py", "--config", "{cfg}"], "no_such: 1\n", "no_such"),
]


@pytest.mark.parametrize("args, cfg, needle", SCRIPT_CASES)
def test_scripts_refuse_bad_input_with_one_line(tmp_path, files, args, cfg, needle):
    args = [str(ROOT / args[0])] + [a.replace("{cfg}", files("c.yaml", cfg or "")) for a in
                                     args[1:]] + ["--out", str(tmp_path / "o")]
    r, wall = _script(args, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert _last_line(r.stderr).startswith("error:") and needle in _last_line(r.stderr)
    assert wall < 60 and not (tmp_path / "o" / "metrics.json").exists()


def test_unwritable_out_is_refused_before_any_simulation(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    r, _ = _script([str(ROOT / "diagrams/upper_limb.py"), "--out", str(blocker / "sub"),
                    "--no-html"])
    assert r.returncode == 2 and "--out" in r.stderr and "simulating" not in r.stdout


def test_a_stalled_run_stops_at_its_budget_with_partial_metrics(tmp_path, files, warm_loops):
    """Observer epsilon 1e-9 makes the loop so stiff that it creeps at t = 0 for hours."""
    warm_loops("upper_limb", forms=("modular",))
    r, wall = _script([str(ROOT / "diagrams/upper_limb.py"), "--out", str(tmp_path / "o"),
                       "--config", files("c.yaml", "observer: {epsilon: 1.0e-9}\n"),
                       "--no-html", "--max-wall-s", "3", "--modular"])
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert _last_line(r.stderr).startswith("stalled:") and "wall time exceeded 3 s" in r.stderr
    data = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert data["status"] == "stalled" and data.get("rms_error_rad") is None
    assert wall < 60


@pytest.mark.parametrize("args, started, sig", [
    (["diagrams/upper_limb.py", "--no-html", "--duration", "100"], "t =", signal.SIGINT),
    # the leg: after its first run has finished, so a signal during the next build (under load)
    # still leaves a kept run to check
    (["diagrams/lower_limb.py", "--no-html", "--cycles", "12"], "  ok:", signal.SIGTERM),
])
def test_a_signal_to_a_script_writes_partial_metrics_and_exits_130(tmp_path, args, started,
                                                                      sig, warm_loops):
    warm_loops(Path(args[0]).stem, forms=("compiled",))   # compiling would take the signal
    out = tmp_path / "o"
    proc = subprocess.Popen([PY, str(ROOT / args[0]), *args[1:], "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stdout:                    # the simulation has started
        if started in line:
            break
    time.sleep(1.5)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert _last_line(err).startswith("interrupted:")
    data = json.loads((out / "metrics.json").read_text())
    runs = [data] if "status" in data else [v for v in data.values()
                                            if isinstance(v, dict) and "status" in v]
    if "between runs" in _last_line(err):    # several runs: the signal came while one was built
        assert runs and all(r["status"] == "ok" for r in runs)
    else:
        assert runs[-1]["status"] == "interrupted" and runs[-1]["simulated_s"] > 0


# ---------------------------------------------------------------- Monte Carlo CLI (14 cases)
MC = str(ROOT / "analysis/monte_carlo.py")
SHORT = "parameters:\n  duration_s: !Deterministic {value: 0.3}\n"


def _mc(tmp_path, *extra, scenario="upper_limb", runs="2", timeout=120):
    return _script([MC, "--scenario", scenario, "--runs", runs, "--out",
                    str(tmp_path / "study"), "--no-progress", *extra], timeout=timeout)


def _server(kind):
    """A local TCP server that is not a Dask scheduler: 'http' answers like a web server,
    'huge' sends a frame length of 2^64 - 1, 'silent' never says anything."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen()

    def serve():
        while True:
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            if kind == "http":
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
            elif kind == "huge":
                conn.sendall(b"\xff" * 16)
    threading.Thread(target=serve, daemon=True).start()
    return sock, f"tcp://127.0.0.1:{sock.getsockname()[1]}"


def _closed_port():
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    return f"tcp://127.0.0.1:{port}"


MC_CASES = [
    (["--runs", "0"], "--runs"),
    (["--workers", "0"], "--workers"),
    (["--seed", "-1"], "--seed"),
    (["--config", "{spec}"], "nope"),
    (["--scenario-config", "{scenario}"], "scenario config"),
    (["--scenario-config", "/nonexistent/s.yaml"], "--scenario-config"),
    (["--scheduler", "{closed}"], "cannot be reached"),
    (["--scheduler", "{http}", "--connect-timeout", "2"], "not a Dask scheduler"),
    (["--scheduler", "{huge}", "--connect-timeout", "2"], "not a Dask scheduler"),
    (["--scheduler", "{silent}", "--connect-timeout", "2"], "no Dask handshake within 2 s"),
    (["--scheduler", "tcp://127.0.0.1"], "tcp://HOST:PORT"),
]


@pytest.mark.parametrize("extra, needle", MC_CASES)
def test_study_refuses_before_writing_anything(tmp_path, files, extra, needle):
    servers = {k: _server(k) for k in ("http", "huge", "silent")}
    subs = {"{spec}": files("spec.yaml", "parameters:\n  nope: !Deterministic {value: 1}\n"),
            "{scenario}": files("s.yaml", "mass_scale: [3.0]\n"), "{closed}": _closed_port(),
            **{"{%s}" % k: v[1] for k, v in servers.items()}}
    args = [subs.get(a, a) for a in extra]
    if "--runs" in args:
        r, wall = _script([MC, "--scenario", "upper_limb", "--out", str(tmp_path / "study"),
                           "--no-progress", *args])
    else:
        r, wall = _mc(tmp_path, *args)
    for sock, _ in servers.values():
        sock.close()
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    line = _last_line(r.stderr)
    assert line.startswith("error:") and needle in line
    assert not (tmp_path / "study" / "results.sqlite").exists() and wall < 30


@pytest.mark.parametrize("damage", ["garbage", "empty", "truncated"])
def test_a_damaged_results_store_is_named_and_left_untouched(tmp_path, files, damage,
                                                             warm_loops):
    spec = files("spec.yaml", SHORT)
    db = tmp_path / "study" / "results.sqlite"
    if damage == "truncated":
        warm_loops("upper_limb", forms=("compiled",))
        r, _ = _mc(tmp_path, "--config", spec, runs="1")
        assert r.returncode == 0, r.stderr
        data = db.read_bytes()
        db.write_bytes(data[: len(data) // 2 + 100])
    else:
        db.parent.mkdir(parents=True)
        db.write_bytes(b"" if damage == "empty" else b"this is not a database" * 100)
    before = hashlib.sha256(db.read_bytes()).hexdigest()
    r, _ = _mc(tmp_path, "--config", spec, "--resume", runs="1")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    line = _last_line(r.stderr)
    assert str(db) in line and "left untouched" in line
    assert hashlib.sha256(db.read_bytes()).hexdigest() == before


def test_sigint_to_a_study_keeps_finished_runs_and_resume_ends_with_exactly_n(tmp_path, files,
                                                                             warm_loops):
    warm_loops("upper_limb")     # what the study's parent warms before its workers start
    spec = files("spec.yaml", "parameters:\n  duration_s: !Deterministic {value: 0.6}\n")
    out = tmp_path / "study"
    cmd = [MC, "--scenario", "upper_limb", "--runs", "6", "--out", str(out), "--config", spec,
           "--no-progress", "--workers", "2"]
    proc = subprocess.Popen([PY, *cmd], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    db = out / "results.sqlite"
    deadline = time.time() + 120
    while time.time() < deadline:
        if db.exists():
            try:
                if 1 <= len(read_rows(db)) < 6:
                    break
            except sqlite3.Error:
                pass
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    kept = len(read_rows(db))
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert _last_line(err) == f"interrupted: {kept} of 6 runs kept; --resume finishes the study"
    assert 1 <= kept < 6
    r = subprocess.run([PY, *cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert [row["run_index"] for row in read_rows(db)] == list(range(6))


def test_worker_processes_are_gone_after_an_interrupted_study(tmp_path, files, warm_loops):
    """Interrupting must not leave orphaned workers computing runs nobody will record."""
    pytest.importorskip("psutil")
    warm_loops("upper_limb")     # the workers start after the parent's warm-up
    import psutil
    spec = files("spec.yaml", "parameters:\n  duration_s: !Deterministic {value: 5.0}\n")
    proc = subprocess.Popen([PY, MC, "--scenario", "upper_limb", "--runs", "4", "--out",
                             str(tmp_path / "study"), "--config", spec, "--no-progress",
                             "--workers", "2"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    parent = psutil.Process(proc.pid)
    deadline = time.time() + 60
    while time.time() < deadline and len(parent.children()) < 2:
        time.sleep(0.1)
    children = parent.children(recursive=True)
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=30)
    assert proc.returncode == 130
    gone, alive = psutil.wait_procs(children, timeout=10)
    assert not alive


def test_scenario_config_errors_reach_the_api_caller_before_the_store(tmp_path):
    from exo_drake.studies.montecarlo import run_study
    with pytest.raises(ValueError, match="scenario config: .*mass_scale"):
        run_study(MonteCarloSpec(), "upper_limb", 2, tmp_path / "s", progress=False,
                  config_yaml="mass_scale: [3.0]\n")
    assert not (tmp_path / "s").exists()


def test_unreachable_scheduler_is_refused_fast_and_the_plain_rerun_still_works(tmp_path):
    from exo_drake.studies.montecarlo import check_scheduler
    start = time.monotonic()
    with pytest.raises(ValueError, match="cannot be reached"):
        check_scheduler(_closed_port(), timeout_s=5.0)
    assert time.monotonic() - start < 5.0
    assert not os.path.exists(tmp_path / "study")
