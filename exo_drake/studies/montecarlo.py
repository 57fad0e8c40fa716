"""Monte Carlo robustness studies of any registered loop, on local processes or a Dask cluster.

A study is a loop (``exo_drake.studies.loops``: a shipped one by name, or a user's
``"package.module:NAME"``), a ``MonteCarloSpec`` (YAML, Drake's schema distributions ``!Uniform``,
``!Gaussian``, ``!Deterministic``, ``!UniformDiscrete``, each on a dotted field of the loop's
scenario: ``exo_drake.studies.study_spec``), a number of runs and a study seed. Run i draws its
parameters, in the order the spec lists them (and, with probability ``fault_probability``, one
fault), from a generator seeded by ``numpy.random.SeedSequence(study_seed).spawn(n)[i]``, so a
run's draw depends on neither the worker nor the order of the runs. Draws happen in the parent; a
worker gets plain numbers and the loop's reference, builds the diagram itself (Drake objects do
not pickle), compiles it (``exo_drake.compiler``: every loop, shipped or the user's, faults
included), simulates and returns plain numbers; the compiled trajectories equal the modular
diagram's.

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

from exo_drake.cli_support import RUN_MARGIN_BYTES, RunStopped, check_free_space
from exo_drake.cli_support import interrupt_signals, prepare_out
from exo_drake.faults import FAULT_KINDS, SEMG_FAULTS, Fault
from exo_drake.params import check_choice, check_duplicate_keys, check_positive, check_range
from exo_drake.params import load_yaml
from exo_drake.studies.loops import Loop, get_loop, reference, run_metrics, simulate_run, warm
from exo_drake.studies.study_execution import (  # noqa: F401 - public names of a study
    MAIN_GUARD,
    Ending,
    check_not_a_worker_start,
    check_scheduler,
    run_in_parent,
    run_on_dask,
    run_on_processes,
)
from exo_drake.studies.study_spec import (
    check_distribution,
    check_distribution_fields,
    check_spec,
    describe,
    sample,
    set_field,
    tagged_yaml,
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

Distribution = typing.Union[Deterministic, Gaussian, Uniform, UniformDiscrete]


@dataclasses.dataclass
class MonteCarloSpec:
    """What a study varies. Loaded from YAML (see ``analysis/monte_carlo_*.yaml``)."""

    parameters: dict[str, Distribution] = dataclasses.field(default_factory=dict)
    """Dotted scenario field -> its distribution (``study_spec``), drawn in this order."""
    fault_probability: float = 0.0
    fault_kinds: list[str] = dataclasses.field(default_factory=list)
    fault_onset_s: Distribution = dataclasses.field(default_factory=lambda: Deterministic(1.0))
    fault_magnitude: dict[str, Distribution] = dataclasses.field(default_factory=dict)
    fault_bias: Distribution = dataclasses.field(default_factory=lambda: Deterministic(0.0))

    def __post_init__(self):
        """What can be checked without the scenario (``validate_spec`` checks the rest)."""
        check_range("fault_probability", self.fault_probability, 0.0, 1.0)
        for name, d in self.parameters.items():
            check_distribution(f"parameters.{name}", d)
        for kind, d in self.fault_magnitude.items():
            check_distribution(f"fault_magnitude.{kind}", d)
        check_distribution("fault_onset_s", self.fault_onset_s)
        check_distribution("fault_bias", self.fault_bias)


def validate_spec(spec: MonteCarloSpec, loop: str | Loop, base=None):
    """Raises ValueError (one line, naming the key) for anything a run would trip over later:
    the fault settings against ``loop``'s fault channels, and every parameter against its
    scenario ``base`` (default: the scenario's defaults; ``study_spec.check_spec``)."""
    loop = get_loop(loop)
    check_range("fault_probability", spec.fault_probability, 0.0, 1.0)
    for kind in spec.fault_kinds:
        check_choice("fault_kinds", kind, set(FAULT_KINDS) - {"none"})
        if not loop.channels(kind):
            family = "sEMG" if kind in SEMG_FAULTS else "joint"
            raise ValueError(f"fault_kinds: {kind!r} cannot be injected in the {loop.name} "
                             f"loop: it has no {family} channels")
    if spec.fault_probability > 0 and not spec.fault_kinds:
        raise ValueError("fault_probability > 0 needs at least one entry in fault_kinds")
    for kind, d in spec.fault_magnitude.items():
        check_choice("fault_magnitude key", kind, set(FAULT_KINDS) - {"none"})
        check_distribution(f"fault_magnitude.{kind}", d)
    check_distribution("fault_onset_s", spec.fault_onset_s)
    check_distribution("fault_bias", spec.fault_bias)
    check_spec(spec, loop, loop.scenario() if base is None else base)


def load_spec(path: str | Path | None, loop: str | Loop,
              config_yaml: str | None = None) -> MonteCarloSpec:
    """The study spec in the YAML file ``path`` (None: an empty spec), checked against
    ``loop``'s scenario (``config_yaml``, or its defaults: ``validate_spec``); a distribution
    missing a field is refused (``study_spec.check_distribution_fields``)."""
    if not path:
        spec = MonteCarloSpec()
    else:
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as err:
            raise OSError(f"{path}: cannot read the study spec ({err.strerror})") from None
        tree = check_duplicate_keys(text, str(path))
        if isinstance(tree, dict) and "controller" in tree:
            raise ValueError(f"{path}: controller: {tree['controller']!r} is not a study key: "
                             f"the lower limb's controller is its loop's, --scenario lower_limb "
                             f"(rbf_fvi) or lower_limb_<kind>")
        check_distribution_fields(tagged_yaml(text), str(path))
        spec = load_yaml(MonteCarloSpec, filename=path)
    loop = get_loop(loop)
    validate_spec(spec, loop, base_scenario(loop, config_yaml))
    return spec


def run_seeds(study_seed: int, n: int) -> list[int]:
    """Per-run seeds, stable in n's prefix: run i's seed does not depend on n."""
    seq = np.random.SeedSequence(study_seed)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in seq.spawn(n)]


def draw(spec: MonteCarloSpec, loop: str | Loop, seed: int) -> tuple[dict, dict]:
    """(parameter values, fault as a dict) of one run, from its seed alone."""
    g = RandomGenerator(seed)
    values = {name: sample(d, g) for name, d in spec.parameters.items()}
    fault = {"kind": "none"}
    u = np.random.default_rng(seed)
    if spec.fault_kinds and u.uniform() < spec.fault_probability:
        kind = spec.fault_kinds[int(u.integers(len(spec.fault_kinds)))]
        magnitude = spec.fault_magnitude.get(kind, Deterministic(0.0))
        fault = {"kind": kind, "channel": int(u.integers(get_loop(loop).channels(kind))),
                 "onset_s": max(0.0, sample(spec.fault_onset_s, g)),
                 "magnitude": max(0.0, sample(magnitude, g)),
                 "bias": sample(spec.fault_bias, g), "seed": int(seed)}
    return values, fault


def base_scenario(loop: Loop, config_yaml: str | None, seed: int = 0):
    """The study's scenario before any draw; a bad ``config_yaml`` is one ValueError line."""
    try:
        return _scenario(loop, {}, seed, config_yaml)
    except ValueError as err:
        raise ValueError(f"scenario config: {err}") from None


def _scenario(loop: Loop, values: dict, seed: int, config_yaml: str | None):
    """The loop's scenario (its YAML ``config_yaml`` or defaults) with the run's seed and draw."""
    s = load_yaml(loop.scenario, data=config_yaml) if config_yaml else loop.scenario()
    if loop.seed_field:
        s = set_field(s, loop.seed_field, seed % (2 ** 31))
    for name, value in values.items():
        s = set_field(s, name, value)
    return s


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


ROW_BYTES = 16 * 2**10
"""Disk space one run takes at most (bytes): its row in the store (a few kB of plain numbers)
and its line in the exported tables, generously: checked before a study starts."""

PROBE_S = 2e-3
"""Simulated time of the setup probe a study runs in its parent before any worker starts."""


def run_one(task: dict) -> dict:
    """One run: build inside the worker, simulate, return plain numbers. Never raises."""
    start = time.perf_counter()
    out = {"run_index": task["run_index"], "seed": task["seed"], "params": task["params"],
           "fault": task["fault"], "metrics": None, "status": "failed", "error": ""}
    try:
        warnings.filterwarnings("ignore", message=".*Assumption 3")
        loop = get_loop(task["scenario"])
        s = _scenario(loop, task["params"], task["seed"], task.get("config_yaml"))
        built, result, why = simulate_run(loop, s, Fault(**task["fault"]))
        m = run_metrics(loop, built, result, s, why)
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


def probe_scenario(loop: Loop, s) -> None:
    """Builds the study's scenario ``s`` (its defaults and YAML, no draw) and simulates
    ``PROBE_S`` in this process; raises ValueError (one line) when it cannot be set up (a missing
    data file, a system that raises), before any worker starts or anything is written."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, result, _ = simulate_run(loop, s, Fault(), PROBE_S)
        problem = result.message if result.status == "error" else ""
    except Exception as err:  # noqa: BLE001 - any setup error is the one line
        problem = f"{type(err).__name__}: {err}"
    if problem:
        raise ValueError(f"the {loop.name} scenario cannot be set up: "
                         f"{problem.strip().splitlines()[0]}")


def run_study(spec: MonteCarloSpec, scenario: str, runs: int, out: str | Path, *,
              workers: int = 1, scheduler: str | None = None, resume: bool = False,
              seed: int = 0, config_yaml: str | None = None, progress: bool = True,
              connect_timeout_s: float = 10.0, worker_timeout_s: float = 60.0) -> Path:
    """Runs (or finishes) a study; returns the path of ``results.sqlite`` once every run has a
    row (``ok`` or ``failed``).

    ``scenario`` names the loop: a registered one (``loops.LOOPS``, by name or as the ``Loop``),
    ``"package.module:NAME"`` or ``"file.py:NAME"`` (``loops.get_loop``; the workers resolve
    the same string). Everything is checked before anything is written to ``out``: the spec
    against the scenario YAML (``config_yaml``), a short run of the scenario
    (``probe_scenario``), the free disk space (``ROW_BYTES`` a run), the results store and the
    scheduler (``check_scheduler``). SIGINT,
    SIGTERM or SIGHUP cancels the pending runs, keeps every finished one and raises
    ``StudyInterrupted`` ("interrupted: k of N runs kept; --resume finishes the study"). Runs
    lost to dead workers or a dead scheduler that could not be run again raise
    ``StudyStopped`` with the counts; a store that cannot be written raises ``StoreError``.
    Lost runs are never stored: ``resume=True`` runs them.
    """
    check_not_a_worker_start()
    scenario = reference(scenario)
    loop = get_loop(scenario)
    check_range("runs", runs, 1)
    check_range("workers", workers, 1)
    check_range("seed", seed, 0)
    check_positive("worker_timeout_s", worker_timeout_s)
    if seed != int(seed):
        raise ValueError(f"seed={seed!r} must be a whole number")
    seeds = run_seeds(int(seed), runs)
    base = base_scenario(loop, config_yaml, seeds[0])
    validate_spec(spec, loop, base)
    out = Path(out)
    check_free_space(out, runs * ROW_BYTES + RUN_MARGIN_BYTES, f"a study of {runs} runs")
    probe_scenario(loop, base)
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
            warm(loop, base)   # compiled once here, loaded by every worker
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
    """Run i as plain numbers for a worker: its draw, seed and the study's settings
    (``scenario``: the loop's reference, which the worker resolves)."""
    params, fault = draw(spec, scenario, seed)
    return {"run_index": i, "seed": seed, "scenario": scenario, "params": params,
            "fault": fault, "config_yaml": config_yaml}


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
    """The spec as the store's identity: the parameters in their (drawing) order."""
    return json.dumps({
        "parameters": [[k, describe(v)] for k, v in spec.parameters.items()],
        "fault_probability": spec.fault_probability,
        "fault_kinds": list(spec.fault_kinds), "fault_onset_s": describe(spec.fault_onset_s),
        "fault_magnitude": {k: describe(v) for k, v in sorted(spec.fault_magnitude.items())},
        "fault_bias": describe(spec.fault_bias)}, sort_keys=True)
