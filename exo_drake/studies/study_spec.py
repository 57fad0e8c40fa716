"""A study's parameters as dotted fields of its loop's scenario, checked before any run.

A parameter is any numeric field of the scenario dataclass, reached by a dotted path:
``controller.gamma``, ``deadzone.b_left[0]``, ``human.strength``. ``name[i]`` is one entry of a
list or tuple field; a list or tuple field named without an index gets the drawn number in every
entry (``controller.gamma`` sets both joints' gamma). An int field gets the draw rounded.

Everything a run would trip over is refused up front, in one line naming the parameter, the
distribution and what is allowed (``check_spec``):

- the path exists (the error lists the fields at the level that failed) and ends at a number;
- the distribution's fields are all given (``check_distribution_fields``: Drake's schema loader
  silently takes 0 for a missing one, so ``!Gaussian {mean: 1}`` would be a constant);
- its bounds are finite and ordered;
- its support fits the field: the scenario is built with the field at each end of the support
  (``support``), so a value the scenario's own validation refuses is an error before any run.
  A Gaussian's support is taken as mean +- ``GAUSSIAN_SIGMAS`` stddev and its draws are
  truncated there (``sample`` clips them), so no draw outside the checked range ever reaches a
  run and none is counted as a controller failure;
- faults start inside the run: ``fault_onset_s``'s support lies in [0, the shortest duration any
  parameter's extremes give), and ``fault_magnitude``'s in what ``Fault`` accepts.

The ends are checked one parameter at a time; a combination of values each valid alone that the
scenario refuses together fails in its run (a ``failed`` row naming the ``ValueError``).
"""

from __future__ import annotations

import dataclasses
import re
import typing

from pydrake.common.schema import Deterministic, Gaussian, Uniform, UniformDiscrete

from exo_drake.faults import Fault
from exo_drake.params import check_range

GAUSSIAN_SIGMAS = 4.0
"""A Gaussian is truncated at mean +- this many standard deviations (6e-5 of its mass lies
outside, clipped to the ends)."""

REQUIRED_FIELDS = {"Gaussian": ("mean", "stddev"), "Uniform": ("min", "max"),
                   "Deterministic": ("value",), "UniformDiscrete": ("values",)}
_STEP = re.compile(r"^([A-Za-z_]\w*)(?:\[(\d+)\])?$")


def describe(d) -> str:
    """A distribution as the spec writes it: ``!Uniform {min: 0.1, max: 0.2}``."""
    if isinstance(d, Gaussian):
        return f"!Gaussian {{mean: {d.mean:g}, stddev: {d.stddev:g}}}"
    if isinstance(d, Uniform):
        return f"!Uniform {{min: {d.min:g}, max: {d.max:g}}}"
    if isinstance(d, UniformDiscrete):
        return f"!UniformDiscrete {{values: {[float(v) for v in d.values]}}}"
    return f"!Deterministic {{value: {d.value:g}}}"


def check_distribution(name: str, d) -> None:
    """Raises unless ``d``'s bounds are finite, its stddev >= 0, its min <= max, its values
    non-empty (what needs no scenario)."""
    if isinstance(d, Gaussian):
        check_range(f"{name}.stddev", d.stddev, 0.0)
        check_range(f"{name}.mean", d.mean)
    elif isinstance(d, Uniform):
        check_range(f"{name}.min", d.min)
        check_range(f"{name}.max", d.max)
        if d.min > d.max:
            raise ValueError(f"{name}: Uniform min={d.min} is above max={d.max}")
        if d.max - d.min == float("inf"):   # Drake draws min + (max - min) u: inf
            raise ValueError(f"{name}: Uniform max - min overflows: every draw would be inf")
    elif isinstance(d, UniformDiscrete):
        if not list(d.values):
            raise ValueError(f"{name}: UniformDiscrete needs at least one value")
        check_range(f"{name}.values", list(d.values))
    elif isinstance(d, Deterministic):
        check_range(f"{name}.value", d.value)


def support(d) -> tuple[float, float]:
    """(lowest, highest) value ``sample`` can return for ``d``."""
    if isinstance(d, Gaussian):
        return (d.mean - GAUSSIAN_SIGMAS * d.stddev, d.mean + GAUSSIAN_SIGMAS * d.stddev)
    if isinstance(d, Uniform):
        return (d.min, d.max)
    if isinstance(d, UniformDiscrete):
        return (float(min(d.values)), float(max(d.values)))
    return (d.value, d.value)


def extremes(d) -> list[float]:
    """The values a support check builds the scenario at: both ends (every value of a
    UniformDiscrete)."""
    if isinstance(d, UniformDiscrete):
        return sorted({float(v) for v in d.values})
    return sorted(set(support(d)))


def sample(d, generator) -> float:
    """One draw of ``d`` from Drake's ``RandomGenerator``; a Gaussian's is clipped to
    ``support``."""
    value = float(d.Sample(generator))
    if isinstance(d, Gaussian):
        lo, hi = support(d)
        value = min(max(value, lo), hi)
    return value


def check_distribution_fields(tree, source: str) -> None:
    """Raises when a distribution in the YAML spec ``tree`` (tags kept: ``tagged_yaml``) lacks a
    field: Drake's loader would fill it with 0 silently."""
    if not isinstance(tree, dict):
        return
    nodes = [(f"parameters.{k}", v) for k, v in (tree.get("parameters") or {}).items()]
    nodes += [(f"fault_magnitude.{k}", v) for k, v in (tree.get("fault_magnitude") or {}).items()]
    nodes += [(k, tree[k]) for k in ("fault_onset_s", "fault_bias") if k in tree]
    for name, node in nodes:
        if not isinstance(node, Tagged) or node.tag not in REQUIRED_FIELDS:
            continue
        given = node.value if isinstance(node.value, dict) else {}
        missing = [f for f in REQUIRED_FIELDS[node.tag] if f not in given]
        if missing:
            shown = "{" + ", ".join(f"{k}: {v}" for k, v in given.items()) + "}"
            raise ValueError(f"{source}: {name}: !{node.tag} {shown} lacks "
                             f"{', '.join(missing)} (Drake's loader would silently take 0); "
                             f"!{node.tag} needs {', '.join(REQUIRED_FIELDS[node.tag])}")


@dataclasses.dataclass
class Tagged:
    """A YAML node with a ``!Tag`` (``tagged_yaml``)."""

    tag: str
    value: object


def tagged_yaml(text: str):
    """``text`` parsed by PyYAML with every ``!Tag`` kept as a ``Tagged`` node."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def any_tag(loader, suffix, node):
        if isinstance(node, yaml.MappingNode):
            return Tagged(suffix, loader.construct_mapping(node, deep=True))
        if isinstance(node, yaml.SequenceNode):
            return Tagged(suffix, loader.construct_sequence(node, deep=True))
        return Tagged(suffix, loader.construct_scalar(node))
    Loader.add_multi_constructor("!", any_tag)
    return yaml.load(text, Loader=Loader)


def _steps(path: str) -> list[tuple[str, int | None]]:
    steps = []
    for part in path.split("."):
        m = _STEP.match(part)
        if not m:
            raise ValueError(f"{path!r} is not a dotted field path (name.name[i]...)")
        steps.append((m.group(1), None if m.group(2) is None else int(m.group(2))))
    return steps


def _field_names(obj) -> str:
    return ", ".join(f.name for f in dataclasses.fields(obj))


def get_field(obj, path: str):
    """The value at dotted ``path`` of the dataclass ``obj``; raises ValueError naming the
    step that does not exist and the fields (or indices) valid there."""
    value, where = obj, ""
    for name, index in _steps(path):
        if not dataclasses.is_dataclass(value):
            raise ValueError(f"{where} is a {type(value).__name__}, it has no field {name!r}")
        if name not in {f.name for f in dataclasses.fields(value)}:
            raise ValueError(f"{type(value).__name__} has no field {name!r}"
                             f"{' (in ' + where + ')' if where else ''}; its fields: "
                             f"{_field_names(value)}")
        value, where = getattr(value, name), f"{where}.{name}" if where else name
        if index is not None:
            if not isinstance(value, (list, tuple)):
                raise ValueError(f"{where} is a {type(value).__name__}, not a list: "
                                 f"{where}[{index}] does not exist")
            if index >= len(value):
                raise ValueError(f"{where} has {len(value)} entries: index {index} is out of "
                                 f"range 0-{len(value) - 1}")
            value, where = value[index], f"{where}[{index}]"
    return value


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def check_numeric(obj, path: str) -> None:
    """Raises unless dotted ``path`` of ``obj`` is a number or a list of numbers."""
    value = get_field(obj, path)
    if dataclasses.is_dataclass(value):
        raise ValueError(f"{path} is a {type(value).__name__}, not a number; its fields: "
                         f"{_field_names(value)}")
    if not (_number(value) or (isinstance(value, (list, tuple)) and value
                               and all(_number(v) for v in value))):
        raise ValueError(f"{path}={value!r} is not a number (nor a list of numbers): only "
                         f"numeric fields can be drawn")


def set_field(obj, path: str, value: float):
    """A copy of the dataclass ``obj`` with dotted ``path`` set to the number ``value``
    (``dataclasses.replace`` down the path, so each level's validation runs): rounded for a
    field annotated ``int`` (or ``list[int]``), in every entry of a list or tuple field named
    without an index."""
    (name, index), rest = _steps(path)[0], path.partition(".")[2]
    current = getattr(obj, name)
    number = int(round(value)) if _whole(type(obj), name) else float(value)
    if index is not None:
        entries = list(current)
        entries[index] = set_field(entries[index], rest, value) if rest else number
        new = type(current)(entries) if isinstance(current, tuple) else entries
    elif rest:
        new = set_field(current, rest, value)
    elif isinstance(current, (list, tuple)):
        new = type(current)(number for _ in current)
    else:
        new = number
    return dataclasses.replace(obj, **{name: new})


def _whole(cls, name: str) -> bool:
    """Whether field ``name`` of the dataclass ``cls`` is annotated as whole numbers: ``int``,
    ``list[int]``, ``tuple[int, ...]``."""
    hint = typing.get_type_hints(cls).get(name)
    if typing.get_origin(hint) in (list, tuple):
        hint = (typing.get_args(hint) or (None,))[0]
    return hint is int


def check_spec(spec, loop, base) -> None:
    """Raises ValueError (one line) unless every parameter of ``spec`` is a numeric field of
    ``loop``'s scenario ``base`` that accepts both ends of its distribution, and every fault
    ``spec`` can draw starts inside the run with a magnitude ``Fault`` accepts."""
    base_duration = loop.duration_s(base)
    durations, shortest = [base_duration], {}
    for name, d in spec.parameters.items():
        label = f"parameters.{name}"
        check_distribution(label, d)
        try:
            check_numeric(base, name)
        except ValueError as err:
            raise ValueError(f"{label}: {err}") from None
        for value in extremes(d):
            try:
                s = set_field(base, name, value)
            except ValueError as err:
                raise ValueError(f"{label}: {describe(d)} reaches {value:g}, which "
                                 f"{type(base).__name__} refuses: {err}") from None
            durations.append(loop.duration_s(s))
            if durations[-1] < shortest.get(name, (None, base_duration))[1]:
                shortest[name] = (value, durations[-1])
    if len(shortest) > 1:      # the parameters that shorten the run, all at their shortest
        s = base
        try:
            for name, (value, _) in shortest.items():
                s = set_field(s, name, value)
        except ValueError as err:
            raise ValueError(f"parameters {', '.join(shortest)} at the ends that give the "
                             f"shortest run are refused together: {err}") from None
        durations.append(loop.duration_s(s))
    _check_faults(spec, min(durations))


def _check_faults(spec, duration_s: float) -> None:
    """Raises unless every fault ``spec`` draws starts in [0, ``duration_s``) and has a
    magnitude ``Fault`` accepts."""
    if not (spec.fault_kinds and spec.fault_probability > 0):
        return
    lo, hi = support(spec.fault_onset_s)
    if lo < 0 or hi >= duration_s:
        raise ValueError(f"fault_onset_s: {describe(spec.fault_onset_s)} reaches "
                         f"[{lo:g}, {hi:g}] s; a fault must start inside the run, in "
                         f"[0, {duration_s:g}) s (the shortest run the parameters give)")
    for kind in spec.fault_kinds:
        d = spec.fault_magnitude.get(kind, Deterministic(0.0))
        for value in extremes(d):
            try:
                Fault(kind=kind, magnitude=value)
            except ValueError as err:
                raise ValueError(f"fault_magnitude.{kind}: {describe(d)} reaches {value:g}, "
                                 f"which Fault(kind={kind!r}) refuses: {err}") from None

