"""Monte Carlo robustness studies on either experiment, on local processes or a Dask cluster.

A study is a ``MonteCarloSpec`` (YAML, Drake's schema distributions ``!Uniform``, ``!Gaussian``,
``!Deterministic``, ``!UniformDiscrete``), a number of runs and a study seed. Run i draws its
parameters (and, with probability ``fault_probability``, one fault) from a generator seeded by
``numpy.random.SeedSequence(study_seed).spawn(n)[i]``, so a run's draw depends on neither the worker
nor the order. Draws happen in the parent; a worker gets plain numbers, builds the diagram itself
(Drake objects do not pickle), simulates and returns plain numbers. Runs use the fused fast paths
(``build_upper_limb(..., fast=True)``, ``build_lower_limb(..., fast=True)``), whose trajectories
equal the modular diagrams'.

Before any worker starts, the parent checks the spec, the scenario YAML, the store and the
scheduler, and builds and simulates ``PROBE_S`` of the scenario (``probe_scenario``). Results go
to SQLite (``study_store``), one row per run committed as it finishes: a run that raises or
diverges is a row with status ``failed`` and its reason. A run that did not run to its end (its
worker or the scheduler died, a signal stopped the study) has no row, and ``resume=True`` runs
only the missing rows, so a study killed at any point (even SIGKILL) ends with exactly N rows.
Where the runs execute, and how dead workers, a dead scheduler and signals are handled, is
``study_execution``.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
import traceback
import typing
import warnings
from pathlib import Path

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.common.schema import Deterministic, Gaussian, Uniform, UniformDiscrete

from exo_drake.cli_support import RunStopped, interrupt_signals, prepare_out
from exo_drake.faults import FAULT_KINDS, SEMG_FAULTS, Fault
from exo_drake.params import check_choice, check_positive, check_range, load_yaml
from exo_drake.studies.study_execution import (  # noqa: F401 - public names of a study
    MAIN_GUARD,
    Ending,
    check_not_a_worker_start,
    check_scheduler,
    run_in_parent,
    run_on_dask,
    run_on_processes,
)
from exo_drake.studies.study_store import (  # noqa: F401 - public names of a study
    StoreError,
    check_store,
    insert_row,
    open_store,
    read_rows,
    status_counts,
    stored_indices,
)
from exo_drake.studies.study_summary import summarise, wilson_interval  # noqa: F401
from exo_drake.studies.warm_up import warm_kernels

Distribution = typing.Union[Deterministic, Gaussian, Uniform, UniformDiscrete]
SCENARIOS = ("upper_limb", "lower_limb")


def _set(obj, path: str, value):
    """dataclasses.replace along a dotted path; ``name[i]`` sets one list entry."""
    head, _, rest = path.partition(".")
    index = None
    if head.endswith("]"):
        head, index = head[:-1].split("[")
        index = int(index)
    current = getattr(obj, head)
    if rest:
        new = _set(current, rest, value)
    elif index is not None:
        new = list(current)
        new[index] = value
        new = type(current)(new) if isinstance(current, tuple) else new
    else:
        new = type(current)(value) if isinstance(current, (int, float)) and not isinstance(
            current, bool) else value
    return dataclasses.replace(obj, **{head: new})


# Parameter name -> dotted field of the scenario it sets (the drawn value replaces the default).
UPPER_LIMB_PARAMETERS = {
    "duration_s": "duration_s",
    "mass_scale_shoulder": "mass_scale[0]",
    "mass_scale_elbow": "mass_scale[1]",
    "inertia_scale_shoulder": "inertia_scale[0]",
    "inertia_scale_elbow": "inertia_scale[1]",
    "rotor_inertia_scale": "rotor_inertia_scale",
    "disturbance_amplitude_Nm": "disturbance_amplitude_Nm",
    "deadzone_left_shoulder_Nm": "deadzone.b_left[0]",
    "deadzone_left_elbow_Nm": "deadzone.b_left[1]",
    "deadzone_right_shoulder_Nm": "deadzone.b_right[0]",
    "deadzone_right_elbow_Nm": "deadzone.b_right[1]",
    "semg_electrode_noise_mv": "human.synthetic.electrode_noise_mv",
    "semg_hum_mv": "human.synthetic.hum_mv",
    "mvc_error_BILH": "human.mvc_error[0]",
    "mvc_error_TRIM": "human.mvc_error[1]",
    "mvc_error_PMJC": "human.mvc_error[2]",
    "mvc_error_DELS": "human.mvc_error[3]",
    "observer_epsilon": "observer.epsilon",
    "K2_shoulder": "controller.K2[0]",
    "K2_elbow": "controller.K2[1]",
}
LOWER_LIMB_PARAMETERS = {
    "cycles": "cycles",
    "plant_mass_scale_hip": "plant_mass_scale[0]",
    "plant_mass_scale_knee": "plant_mass_scale[1]",
    "model_mass_scale_hip": "model_mass_scale[0]",
    "model_mass_scale_knee": "model_mass_scale[1]",
    "model_inertia_scale_hip": "model_inertia_scale[0]",
    "model_inertia_scale_knee": "model_inertia_scale[1]",
    "friction_hip_Nms": "friction_Nms[0]",
    "friction_knee_Nms": "friction_Nms[1]",
    "disturbance_amplitude_Nm": "disturbance_amplitude_Nm",
    "k_imp": "straps.stiffness_Nm_per_rad",
    "strength": "human.strength",
}
PARAMETERS = {"upper_limb": UPPER_LIMB_PARAMETERS, "lower_limb": LOWER_LIMB_PARAMETERS}
FAULT_CHANNELS = {"upper_limb": {"semg": 4, "joint": 2}, "lower_limb": {"semg": 0, "joint": 2}}


@dataclasses.dataclass
class MonteCarloSpec:
    """What a study varies. Loaded from YAML (see ``analysis/monte_carlo_*.yaml``)."""

    parameters: dict[str, Distribution] = dataclasses.field(default_factory=dict)
    controller: str = "rbf_fvi"
    """Lower limb: which of the four controllers."""
    fault_probability: float = 0.0
    fault_kinds: list[str] = dataclasses.field(default_factory=list)
    fault_onset_s: Distribution = dataclasses.field(default_factory=lambda: Deterministic(1.0))
    fault_magnitude: dict[str, Distribution] = dataclasses.field(default_factory=dict)
    fault_bias: Distribution = dataclasses.field(default_factory=lambda: Deterministic(0.0))

    def __post_init__(self):
        """What can be checked without the scenario (``validate_spec`` checks the rest)."""
        check_range("fault_probability", self.fault_probability, 0.0, 1.0)
        for name, d in self.parameters.items():
            _check_distribution(name, d)
        for kind, d in self.fault_magnitude.items():
            _check_distribution(f"fault_magnitude.{kind}", d)
        _check_distribution("fault_onset_s", self.fault_onset_s)
        _check_distribution("fault_bias", self.fault_bias)


def _check_distribution(name: str, d):
    if isinstance(d, Gaussian):
        check_range(f"{name}.stddev", d.stddev, 0.0)
        check_range(f"{name}.mean", d.mean)
    elif isinstance(d, Uniform):
        check_range(f"{name}.min", d.min)
        check_range(f"{name}.max", d.max)
        if d.min > d.max:
            raise ValueError(f"{name}: Uniform min={d.min} is above max={d.max}")
    elif isinstance(d, UniformDiscrete):
        if not list(d.values):
            raise ValueError(f"{name}: UniformDiscrete needs at least one value")
    elif isinstance(d, Deterministic):
        check_range(f"{name}.value", d.value)


def validate_spec(spec: MonteCarloSpec, scenario: str):
    """Raises ValueError (naming the key) for anything a run would trip over later."""
    check_choice("scenario", scenario, set(SCENARIOS))
    allowed = PARAMETERS[scenario]
    for name, d in spec.parameters.items():
        if name not in allowed:
            raise ValueError(f"unknown parameter {name!r} for the {scenario} scenario; allowed: "
                             f"{sorted(allowed)}")
        _check_distribution(name, d)
    check_range("fault_probability", spec.fault_probability, 0.0, 1.0)
    for kind in spec.fault_kinds:
        check_choice("fault_kinds", kind, set(FAULT_KINDS) - {"none"})
        if kind in SEMG_FAULTS and not FAULT_CHANNELS[scenario]["semg"]:
            raise ValueError(f"fault kind {kind!r} needs sEMG, which the {scenario} scenario "
                             f"does not have")
    if spec.fault_probability > 0 and not spec.fault_kinds:
        raise ValueError("fault_probability > 0 needs at least one entry in fault_kinds")
    for kind, d in spec.fault_magnitude.items():
        check_choice("fault_magnitude key", kind, set(FAULT_KINDS) - {"none"})
        _check_distribution(f"fault_magnitude.{kind}", d)
    _check_distribution("fault_onset_s", spec.fault_onset_s)
    _check_distribution("fault_bias", spec.fault_bias)
    if scenario == "lower_limb":
        from exo_drake.control.variable_impedance import CONTROLLERS
        check_choice("controller", spec.controller, set(CONTROLLERS))


def load_spec(path: str | Path, scenario: str) -> MonteCarloSpec:
    spec = load_yaml(MonteCarloSpec, filename=path) if path else MonteCarloSpec()
    validate_spec(spec, scenario)
    return spec


def run_seeds(study_seed: int, n: int) -> list[int]:
    """Per-run seeds, stable in n's prefix: run i's seed does not depend on n."""
    seq = np.random.SeedSequence(study_seed)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in seq.spawn(n)]


def draw(spec: MonteCarloSpec, scenario: str, seed: int) -> tuple[dict, dict]:
    """(parameter values, fault as a dict) of one run, from its seed alone."""
    g = RandomGenerator(seed)
    values = {name: float(d.Sample(g)) for name, d in sorted(spec.parameters.items())}
    fault = {"kind": "none"}
    u = np.random.default_rng(seed)
    if spec.fault_kinds and u.uniform() < spec.fault_probability:
        kind = spec.fault_kinds[int(u.integers(len(spec.fault_kinds)))]
        n_ch = FAULT_CHANNELS[scenario]["semg" if kind in SEMG_FAULTS else "joint"]
        magnitude = spec.fault_magnitude.get(kind, Deterministic(0.0))
        fault = {"kind": kind, "channel": int(u.integers(n_ch)),
                 "onset_s": max(0.0, float(spec.fault_onset_s.Sample(g))),
                 "magnitude": max(0.0, float(magnitude.Sample(g))),
                 "bias": float(spec.fault_bias.Sample(g)), "seed": int(seed)}
    return values, fault


def _scenario(scenario: str, values: dict, seed: int, config_yaml: str | None):
    if scenario == "upper_limb":
        from exo_drake.experiments.upper_limb import UpperLimbScenario as cls
    else:
        from exo_drake.experiments.lower_limb import LowerLimbScenario as cls
    s = load_yaml(cls, data=config_yaml) if config_yaml else cls()
    if scenario == "upper_limb":
        s = _set(s, "human.seed", seed % (2 ** 31))
    for name, value in values.items():
        field = PARAMETERS[scenario][name]
        s = _set(s, field, int(round(value)) if isinstance(_get(s, field), int) else value)
    return s


def _get(obj, path: str):
    """The value at a dotted path (``name[i]`` for a list entry)."""
    head, _, rest = path.partition(".")
    index = None
    if head.endswith("]"):
        head, index = head[:-1].split("[")
    value = getattr(obj, head)
    if rest:
        return _get(value, rest)
    return value[int(index)] if index is not None else value


def _plain(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _wall_budget(s) -> float:
    """Wall time after which a run counts as stalled: 20x the simulated time, at least a minute,
    at most the scenario's own ``max_wall_s``."""
    return min(s.max_wall_s, max(60.0, 20.0 * s.duration_s))


PROBE_S = 2e-3
"""Simulated time of the setup probe a study runs in its parent before any worker starts."""


def _simulate(scenario: str, s, controller: str | None, fault: Fault, duration_s: float):
    """Builds one run's fused diagram and simulates ``duration_s``; a loop too stiff for the fast
    path is built and simulated again as the modular diagram, whose error control takes the
    steps the draw needs. Returns (built, result, measure(built, result), stiff)."""
    from exo_drake.experiments.fused_loop import TOO_STIFF
    from exo_drake.simulation import simulate
    if scenario == "upper_limb":
        from exo_drake.experiments.upper_limb import build_upper_limb, initial_context, metrics

        def build(fast):
            return build_upper_limb(s, fault=fault, fast=fast)

        def measure(built, result):
            return metrics(built, result, s)
    else:
        from exo_drake.experiments.lower_limb import build_lower_limb, initial_context, metrics

        def build(fast):
            return build_lower_limb(s, controller, fault=fault, fast=fast)
        measure = metrics

    def run(fast):
        built = build(fast)
        return built, simulate(built.diagram, duration_s, context=initial_context(built, s),
                               max_wall_s=_wall_budget(s))
    built, result = run(True)                 # the same runs, faster
    stiff = result.status == "error" and TOO_STIFF in result.message
    if stiff:
        built, result = run(False)
    if result.status == "interrupted":        # not a result: --resume runs it again
        raise KeyboardInterrupt(result.message)
    return built, result, lambda: measure(built, result), stiff


def run_one(task: dict) -> dict:
    """One run: build inside the worker, simulate, return plain numbers. Never raises."""
    from exo_drake.experiments.fused_loop import TOO_STIFF
    start = time.perf_counter()
    out = {"run_index": task["run_index"], "seed": task["seed"], "params": task["params"],
           "fault": task["fault"], "metrics": None, "status": "failed", "error": ""}
    try:
        warnings.filterwarnings("ignore", message=".*Assumption 3")
        s = _scenario(task["scenario"], task["params"], task["seed"], task.get("config_yaml"))
        _, result, measure, stiff = _simulate(task["scenario"], s, task.get("controller"),
                                              Fault(**task["fault"]), s.duration_s)
        m = measure()
        if stiff:
            m["warnings"] = [*m.get("warnings", []), "simulated with the modular diagram: "
                             + TOO_STIFF]
        out["metrics"] = _plain({k: v for k, v in m.items() if k not in ("message",)})
        if result.ok:
            out["status"] = "ok"
        else:
            out["error"] = f"{result.status}: {result.message}"
    except Exception as err:  # recorded, never dropped
        out["error"] = f"{type(err).__name__}: {err}".splitlines()[0]
        out["traceback"] = traceback.format_exc(limit=4)
    out["wall_time_s"] = time.perf_counter() - start
    return out


def probe_scenario(scenario: str, s, controller: str) -> None:
    """Builds the study's scenario (its defaults and YAML, no draw) and simulates ``PROBE_S`` in
    this process; raises ValueError (one line) when it cannot be set up (a missing data file, a
    system that raises), before any worker starts or anything is written."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, result, _, _ = _simulate(scenario, s, controller, Fault(), PROBE_S)
        problem = result.message if result.status == "error" else ""
    except Exception as err:  # noqa: BLE001 - any setup error is the one line
        problem = f"{type(err).__name__}: {err}"
    if problem:
        raise ValueError(f"the {scenario} scenario cannot be set up: "
                         f"{problem.strip().splitlines()[0]}")


def run_study(spec: MonteCarloSpec, scenario: str, runs: int, out: str | Path, *,
              workers: int = 1, scheduler: str | None = None, resume: bool = False,
              seed: int = 0, config_yaml: str | None = None, progress: bool = True,
              connect_timeout_s: float = 10.0, worker_timeout_s: float = 60.0) -> Path:
    """Runs (or finishes) a study; returns the path of ``results.sqlite`` once every run has a
    row (``ok`` or ``failed``).

    Everything is checked before anything is written to ``out``: the spec, the scenario YAML
    (``config_yaml``), a short run of the scenario (``probe_scenario``), the results store and
    the scheduler (``check_scheduler``). SIGINT, SIGTERM or SIGHUP cancels the pending runs,
    keeps every finished one and raises ``StudyInterrupted`` ("interrupted: k of N runs kept;
    --resume finishes the study"). Runs lost to dead workers or a dead scheduler that could not
    be run again raise ``StudyStopped`` with the counts; a store that cannot be written raises
    ``StoreError``. Lost runs are never stored: ``resume=True`` runs them.
    """
    check_not_a_worker_start()
    validate_spec(spec, scenario)
    check_range("runs", runs, 1)
    check_range("workers", workers, 1)
    check_range("seed", seed, 0)
    check_positive("worker_timeout_s", worker_timeout_s)
    if seed != int(seed):
        raise ValueError(f"seed={seed!r} must be a whole number")
    seeds = run_seeds(int(seed), runs)
    try:
        s = _scenario(scenario, {}, seeds[0], config_yaml)
    except ValueError as err:
        raise ValueError(f"scenario config: {err}") from None
    probe_scenario(scenario, s, spec.controller)
    out = Path(out)
    db_path = out / "results.sqlite"
    check_store(db_path)
    if scheduler:
        check_scheduler(scheduler, connect_timeout_s)
    prepare_out(out)
    identity = {"scenario": scenario, "runs": str(runs), "seed": str(seed),
                "spec": _spec_text(spec), "config": config_yaml or ""}
    con = open_store(db_path, identity, resume)
    try:
        done = stored_indices(con, db_path)
        tasks = [_task(spec, scenario, i, seeds[i], config_yaml)
                 for i in range(runs) if i not in done]

        def execute(record):
            if not tasks:
                return Ending()    # nothing left: a resumed study that had finished
            if scheduler:
                return run_on_dask(run_one, scheduler, tasks, record, connect_timeout_s,
                                   worker_timeout_s)
            if workers == 1:
                return run_in_parent(run_one, tasks, record)
            warm_kernels((scenario,))   # compiled once here, loaded by every worker
            return run_on_processes(run_one, workers, tasks, record)
        ending = _execute(execute, con, db_path, runs, len(done), progress and scenario)
        counts = status_counts(con, db_path)
    finally:
        con.close()
    for line in ending.warnings if ending else ():
        print(f"warning: {line}", file=sys.stderr)
    kept = sum(counts.values())
    if ending is None:
        raise StudyInterrupted(f"{kept} of {runs} runs kept; --resume finishes the study")
    if kept < runs:
        raise StudyStopped(f"{ending.reason or 'runs were lost'}; {counts.get('ok', 0)} ok, "
                           f"{counts.get('failed', 0)} failed, {runs - kept} lost of {runs} "
                           f"runs; --resume runs the lost ones again")
    return db_path


def _task(spec: MonteCarloSpec, scenario: str, i: int, seed: int, config_yaml) -> dict:
    """Run i as plain numbers for a worker: its draw, seed and the study's settings."""
    params, fault = draw(spec, scenario, seed)
    return {"run_index": i, "seed": seed, "scenario": scenario, "params": params,
            "fault": fault, "controller": spec.controller, "config_yaml": config_yaml}


def _execute(execute, con, db_path: Path, runs: int, stored: int, bar_title) -> Ending | None:
    """Calls ``execute(record)`` under ``interrupt_signals``, committing each row as it comes
    (with a progress bar titled ``bar_title`` unless that is falsy); returns its ``Ending``, or
    None when a signal interrupted the study. A row the store refuses is a ``StoreError``."""
    bar = None
    if bar_title:
        from tqdm import tqdm
        bar = tqdm(total=runs, initial=stored, unit="run", desc=f"{bar_title} study")
    recorded = set()
    failed = [0]

    def record(row):
        if row["run_index"] in recorded:
            return
        insert_row(con, db_path, row)
        recorded.add(row["run_index"])
        failed[0] += row["status"] != "ok"
        if bar is not None:
            bar.set_postfix(failed=failed[0])
            bar.update(1)
    try:
        with interrupt_signals():
            return execute(record)
    except KeyboardInterrupt:
        return None
    except StoreError as err:
        raise StoreError(f"{err}; {len(recorded) + stored} of {runs} runs are committed and "
                         f"kept, --resume runs the rest") from None
    finally:
        if bar is not None:
            bar.close()


class StudyInterrupted(RunStopped):
    """A study stopped by SIGINT, SIGTERM or SIGHUP after committing every finished run."""

    def __init__(self, message: str):
        super().__init__("interrupted", message)


class StudyStopped(RunStopped):
    """A study that ended with runs lost (dead workers, a dead scheduler), every finished run
    committed; ``run_main`` exits 2."""

    def __init__(self, message: str):
        super().__init__("stopped", message)


def _spec_text(spec: MonteCarloSpec) -> str:
    def describe(d):
        if isinstance(d, Gaussian):
            return f"Gaussian({d.mean}, {d.stddev})"
        if isinstance(d, Uniform):
            return f"Uniform({d.min}, {d.max})"
        if isinstance(d, UniformDiscrete):
            return f"UniformDiscrete({list(d.values)})"
        return f"Deterministic({d.value})"
    return json.dumps({
        "parameters": {k: describe(v) for k, v in sorted(spec.parameters.items())},
        "controller": spec.controller, "fault_probability": spec.fault_probability,
        "fault_kinds": list(spec.fault_kinds), "fault_onset_s": describe(spec.fault_onset_s),
        "fault_magnitude": {k: describe(v) for k, v in sorted(spec.fault_magnitude.items())},
        "fault_bias": describe(spec.fault_bias)}, sort_keys=True)
