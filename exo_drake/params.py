"""Parameter validation and typed YAML loading shared by every block's parameter dataclass.

Every block's parameters are a frozen ``@dataclass`` validated in ``__post_init__`` with the
``check_*`` helpers here, so that a bad value raises ``ValueError`` naming the field, the value and
what is allowed. ``load_yaml`` reads such a dataclass from YAML through Drake's
``yaml_load_typed`` (unknown keys and wrong types are rejected).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
import typing
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed


def _show(value, arr: np.ndarray | None = None) -> str:
    """``value`` as a one-line error message shows it: in full when small, else by its shape."""
    if arr is None:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            return repr(value)
    if arr.size > 8:
        return f"<{arr.size} values, shape {arr.shape}>"
    return repr(arr.tolist()) if isinstance(value, np.ndarray) else repr(value)


def check_finite(name: str, value) -> np.ndarray:
    """Returns ``value`` as a float array; raises if any entry is NaN or infinite, naming the
    first such entry's index when ``value`` has more than a few entries."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} must be a number or a list of numbers") from None
    if not np.all(np.isfinite(arr)):
        if arr.size <= 8:
            raise ValueError(f"{name}={_show(value, arr)} must be finite (no NaN or inf)")
        first_non_finite(name, arr)
    return arr


def check_range(name: str, value, low=-math.inf, high=math.inf, *, low_open=False,
                high_open=False):
    """Raises unless every entry of ``value`` lies in the interval from ``low`` to ``high``."""
    arr = check_finite(name, value)
    bad_low = arr <= low if low_open else arr < low
    bad_high = arr >= high if high_open else arr > high
    if np.any(bad_low) or np.any(bad_high):
        lb, rb = ("(" if low_open else "["), (")" if high_open else "]")
        where = ""
        if arr.ndim:
            index = tuple(int(i) for i in np.argwhere(bad_low | bad_high)[0])
            where = f" (entry {index[0] if len(index) == 1 else index} is {arr[index]})"
        raise ValueError(f"{name}={_show(value, arr)} is outside the allowed range "
                         f"{lb}{low}, {high}{rb}{where}")
    return value


def check_positive(name: str, value):
    """Raises unless every entry of ``value`` is finite and strictly positive."""
    return check_range(name, value, 0.0, low_open=True)


def machine_memory_bytes() -> float:
    """This machine's physical memory (bytes; infinite where the OS does not say)."""
    import os

    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return math.inf


def check_fits_in_memory(name: str, value: float, bytes_per_unit: float, unit: str,
                         fraction: float = 0.5) -> None:
    """Raises unless ``value`` (a duration, a count) times ``bytes_per_unit`` fits in
    ``fraction`` of this machine's memory: checked before anything is allocated, so a duration
    of 1e7 s is one line naming it, not an attempt to allocate hundreds of GiB."""
    limit = fraction * machine_memory_bytes()
    need = float(value) * bytes_per_unit
    if need > limit:
        raise ValueError(f"{name}={value:g} would need about {need / 2**30:.3g} GiB "
                         f"({bytes_per_unit / 2**20:.2g} MiB per {unit}); this machine allows at "
                         f"most {limit / bytes_per_unit:.4g} {unit} ({fraction:.0%} of its "
                         f"{machine_memory_bytes() / 2**30:.3g} GiB)")


def check_size(name: str, value, size: int):
    """Raises unless ``value`` has exactly ``size`` entries."""
    if np.size(value) != size:
        raise ValueError(f"{name}={_show(value)} must have {size} entries, got {np.size(value)}")
    return value


def check_integer(name: str, value, low=None, high=None):
    """Raises unless every entry of ``value`` is a whole number (an int, or a float such as
    3.0), optionally within [low, high]."""
    arr = check_finite(name, value)
    if np.any(arr != np.round(arr)) or isinstance(value, bool):
        raise ValueError(f"{name}={_show(value, arr)} must be a whole number")
    check_range(name, value, -math.inf if low is None else low,
                math.inf if high is None else high)
    return value


def check_shape(name: str, value, shape: tuple) -> np.ndarray:
    """Raises unless ``value`` is a finite array of exactly ``shape`` (e.g. (2, 2))."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={_show(value)} must be a {' x '.join(map(str, shape))} array "
                         f"of numbers") from None
    if arr.shape != tuple(shape):
        raise ValueError(f"{name}={_show(value, arr)} must have shape {tuple(shape)}, got "
                         f"{arr.shape}")
    return check_finite(name, arr)


def first_non_finite(name: str, values) -> None:
    """Raises naming the index and value of the first NaN or infinite entry of ``values``
    (never the whole array)."""
    arr = np.asarray(values, dtype=float)
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        index = tuple(int(i) for i in bad[0])
        where = index[0] if len(index) == 1 else index
        raise ValueError(f"{name} must be finite: entry {where} is {arr[index]} "
                         f"({len(bad)} of {arr.size} entries are not finite)")


def check_choice(name: str, value, choices):
    """Raises unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name}={value!r} is not one of {sorted(choices)}")
    return value


def check_positive_definite(name: str, matrix) -> np.ndarray:
    """Raises unless ``matrix`` is a finite, symmetric, positive-definite square matrix."""
    m = np.atleast_2d(check_finite(name, matrix))
    if m.shape[0] != m.shape[1] or not np.allclose(m, m.T):
        raise ValueError(f"{name}={_show(matrix, m)} must be a symmetric square matrix")
    if np.min(np.linalg.eigvalsh(m)) <= 0.0:
        raise ValueError(f"{name}={_show(matrix, m)} must be positive definite "
                         f"(smallest eigenvalue {np.min(np.linalg.eigvalsh(m)):.3g})")
    return m


@functools.cache
def _mutable_mirror(cls):
    """An unfrozen dataclass with ``cls``'s fields, for ``yaml_load_typed`` to fill in.

    ``yaml_load_typed`` assigns fields one by one, which a frozen dataclass forbids; loading into a
    mirror and then calling ``cls(**fields)`` keeps the frozen class and runs its validation.
    """
    hints = typing.get_type_hints(cls)
    fields = []
    for f in dataclasses.fields(cls):
        ftype = hints[f.name]
        if dataclasses.is_dataclass(ftype):
            default = dataclasses.field(default_factory=_mirror_default(ftype))
            ftype = _mutable_mirror(ftype)
        elif typing.get_origin(ftype) is tuple:
            # yaml_load_typed reads no tuples: a homogeneous tuple is read as a list, converted
            # back (and its length checked) by ``_from_mirror``
            ftype = list[typing.get_args(ftype)[0]]
            default = dataclasses.field(default_factory=lambda v=f.default: list(v))
        elif f.default is not dataclasses.MISSING:
            default = dataclasses.field(default=f.default)
        else:
            default = dataclasses.field(default_factory=f.default_factory)
        fields.append((f.name, ftype, default))
    return dataclasses.make_dataclass(cls.__name__, fields)


def _mirror_default(cls):
    def make():
        return _to_mirror(cls())
    return make


def _to_mirror(obj):
    mirror = _mutable_mirror(type(obj))
    kwargs = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        kwargs[f.name] = (_to_mirror(v) if dataclasses.is_dataclass(v)
                          else list(v) if isinstance(v, tuple) else v)
    return mirror(**kwargs)


def _from_mirror(cls, mirror):
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        v = getattr(mirror, f.name)
        hint = hints[f.name]
        if dataclasses.is_dataclass(v):
            v = _from_mirror(hint, v)
        elif typing.get_origin(hint) is tuple:
            n = len([a for a in typing.get_args(hint) if a is not Ellipsis])
            if Ellipsis not in typing.get_args(hint) and len(v) != n:
                raise ValueError(f"{f.name}={v!r} must have {n} entries, got {len(v)}")
            v = tuple(v)
        kwargs[f.name] = v
    return cls(**kwargs)


ALIAS_EXPANSION_LIMIT = 100_000
"""How many nodes a YAML document's aliases (``*name``, ``<<: *name``) may add to what is
written, once expanded: a few nested aliases can stand for billions of nodes (an alias bomb)."""

_MERGE_TAG = "tag:yaml.org,2002:merge"


def _expanded_size(root, source: str) -> tuple[int, int]:
    """(nodes of the composed document ``root`` with every alias written out, distinct nodes
    written); memoised, so a bomb is counted without being expanded. An alias inside its own
    anchor (a cycle) is a ``ValueError``."""
    import yaml

    sizes, active = {}, set()

    def size(node) -> int:
        if id(node) in sizes:
            return sizes[id(node)]
        if id(node) in active:
            raise ValueError(f"{source}: the anchor at line {node.start_mark.line + 1} holds an "
                             f"alias to itself (a recursive YAML document): write the values out")
        active.add(id(node))
        n = 1
        if isinstance(node, yaml.SequenceNode):
            n += sum(size(child) for child in node.value)
        elif isinstance(node, yaml.MappingNode):
            n += sum(size(k) + size(v) for k, v in node.value)
        active.discard(id(node))
        sizes[id(node)] = n
        return n
    return (size(root) if root is not None else 0), len(sizes)


def _merged_keys(loader, node, source: str) -> set:
    """The keys a mapping ``node`` takes from its merge keys (``<<: *base``, ``<<: [*a, *b]``);
    a key two merged mappings both give is a ``ValueError`` (which one wins is easy to get
    wrong; an explicit key in ``node`` itself overrides a merged one, as YAML says)."""
    import yaml

    merged = {}
    for key_node, value_node in node.value:
        if key_node.tag != _MERGE_TAG:
            continue
        sources = value_node.value if isinstance(value_node, yaml.SequenceNode) else [value_node]
        for src in sources:
            if not isinstance(src, yaml.MappingNode):
                raise ValueError(f"{source}: the merge key '<<' at line "
                                 f"{key_node.start_mark.line + 1} must name mappings (<<: *base)")
            keys = {loader.construct_object(k) for k, _ in src.value if k.tag != _MERGE_TAG}
            keys |= _merged_keys(loader, src, source)
            twice = sorted(map(str, keys & set(merged)))
            if twice:
                raise ValueError(f"{source}: duplicate key {twice[0]!r}: two mappings merged at "
                                 f"line {key_node.start_mark.line + 1} both give it; give it once "
                                 f"(or explicitly beside the '<<')")
            merged.update(dict.fromkeys(keys))
    return set(merged)


def check_duplicate_keys(text: str, source: str = "<string>"):
    """The YAML ``text`` parsed (tags such as Drake's ``!Uniform`` kept as plain nodes), or a
    one-line ``ValueError`` naming ``source``: a key that a mapping repeats (YAML parsers keep
    the last one silently) or that two mappings merged into one (``<<: [*a, *b]``) both give,
    aliases that would expand to more than ``ALIAS_EXPANSION_LIMIT`` extra nodes (an alias bomb,
    refused before anything is expanded), an alias inside its own anchor, nesting deeper than
    the parser can follow, and text that is not YAML. Merge keys (``<<: *base``) and aliases
    are otherwise read as YAML defines them, as Drake's loader reads them."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def mapping(loader, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == _MERGE_TAG:
                continue
            key = loader.construct_object(key_node, deep=deep)
            if key in seen:
                line = key_node.start_mark.line + 1
                raise ValueError(f"{source}: duplicate key {key!r} (line {line})")
            seen.add(key)
        _merged_keys(loader, node, source)
        return loader.construct_mapping(node, deep=deep)

    def any_tag(loader, suffix, node):
        if isinstance(node, yaml.MappingNode):
            return mapping(loader, node)
        if isinstance(node, yaml.SequenceNode):
            return loader.construct_sequence(node)
        return loader.construct_scalar(node)

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    Loader.add_multi_constructor("!", any_tag)
    loader = Loader(text)
    try:
        root = loader.get_single_node()
        expanded, written = _expanded_size(root, source)
        if expanded - written > ALIAS_EXPANSION_LIMIT:
            raise ValueError(f"{source}: its aliases would expand to about "
                             f"{float(expanded):.3g} nodes from {written} written (more than "
                             f"{ALIAS_EXPANSION_LIMIT} added: an alias bomb?); refused: write "
                             f"the values out or nest fewer aliases")
        return loader.construct_document(root) if root is not None else None
    except yaml.YAMLError as err:
        raise ValueError(f"{source}: not valid YAML: {str(err).splitlines()[0]}") from None
    except RecursionError:
        raise ValueError(f"{source}: nested deeper than the YAML parser can follow "
                         f"(about {sys.getrecursionlimit()} levels)") from None
    finally:
        loader.dispose()


def check_yaml_shapes(cls, tree, source: str = "<string>", where: str = "") -> None:
    """Raises ``ValueError`` naming the field (its dotted name) where the YAML ``tree`` gives a
    key that is not a field (also one an alias or merge key brought in), a scalar for a list, a
    flat list for a matrix, or a scalar for a nested parameter set (before the typed loader,
    whose messages for these are Python type errors or do not say where the key is)."""
    if not isinstance(tree, dict) or not dataclasses.is_dataclass(cls):
        return
    hints = typing.get_type_hints(cls)
    for key, value in tree.items():
        hint = hints.get(key)
        name = f"{where}{key}"
        if hint is None:
            known = ", ".join(f.name for f in dataclasses.fields(cls))
            raise ValueError(f"{source}: {name} is not a field of {cls.__name__} "
                             f"(its fields: {known})")
        if value is None:
            if type(None) in typing.get_args(hint):
                continue                   # an optional field: null means None
            raise ValueError(f"{source}: {name} is null: give a value, or leave the key out "
                             f"to keep the default")
        if dataclasses.is_dataclass(hint):
            if not isinstance(value, dict):
                raise ValueError(f"{source}: {name}={value!r} must be a mapping of "
                                 f"{hint.__name__} fields")
            check_yaml_shapes(hint, value, source, f"{name}.")
        elif typing.get_origin(hint) in (list, tuple):
            if not isinstance(value, list):
                raise ValueError(f"{source}: {name}={value!r} must be a list (for example "
                                 f"[{value!r}, ...])")
            inner = (typing.get_args(hint) or (None,))[0]
            if typing.get_origin(inner) in (list, tuple):
                for i, row in enumerate(value):
                    if not isinstance(row, list):
                        raise ValueError(f"{source}: {name}[{i}]={row!r} must be a list: "
                                         f"{name} is a matrix, one list per row")


def load_yaml(cls, *, filename: str | Path | None = None, data: str | None = None,
              child_name: str | None = None, defaults=None):
    """Reads a parameter dataclass of type ``cls`` from a YAML file or string.

    Keys absent from the YAML keep their value in ``defaults`` (or the class defaults). Unknown
    keys and wrong types raise ``ValueError`` naming the key; values are validated by ``cls``.
    """
    if (filename is None) == (data is None):
        raise ValueError("load_yaml needs exactly one of filename= or data=")
    base = _to_mirror(defaults if defaults is not None else cls())
    src = filename if filename is not None else "<string>"
    if filename is not None:
        try:
            text = Path(filename).read_text(encoding="utf-8")
        except OSError as err:
            raise OSError(f"{filename}: cannot read the YAML file ({err.strerror})") from None
        except UnicodeDecodeError as err:
            raise ValueError(f"{filename}: not UTF-8 text (byte {err.object[err.start]:#04x} at "
                             f"offset {err.start}); save the YAML file as UTF-8") from None
    else:
        text = data
    tree = check_duplicate_keys(text, str(src))
    check_yaml_shapes(cls, tree if child_name is None else (tree or {}).get(child_name),
                      str(src))
    try:
        mirror = yaml_load_typed(schema=_mutable_mirror(cls), filename=str(filename) if filename
                                 else None, data=data, child_name=child_name, defaults=base)
    except RuntimeError as err:
        raise ValueError(f"{src}: {err}") from None
    return _from_mirror(cls, mirror)


def _plain(value):
    """A dataclass field's value as YAML writes it: tuples as lists, NumPy as Python numbers."""
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def dump_yaml(params) -> str:
    """Every field of the parameter dataclass ``params``, nested ones included, as the YAML text
    that ``load_yaml(type(params), data=...)`` reads back to an equal object (floats are written
    with ``repr``'s round-trip precision)."""
    import yaml

    return yaml.safe_dump(_plain(params), sort_keys=False, default_flow_style=None, width=100)
