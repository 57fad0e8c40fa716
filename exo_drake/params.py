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
import typing
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed


def check_finite(name: str, value) -> np.ndarray:
    """Returns ``value`` as a float array; raises if any entry is NaN or infinite."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={value!r} must be finite (no NaN or inf)")
    return arr


def check_range(name: str, value, low=-math.inf, high=math.inf, *, low_open=False,
                high_open=False):
    """Raises unless every entry of ``value`` lies in the interval from ``low`` to ``high``."""
    arr = check_finite(name, value)
    bad_low = arr <= low if low_open else arr < low
    bad_high = arr >= high if high_open else arr > high
    if np.any(bad_low) or np.any(bad_high):
        lb, rb = ("(" if low_open else "["), (")" if high_open else "]")
        raise ValueError(f"{name}={value!r} is outside the allowed range {lb}{low}, {high}{rb}")
    return value


def check_positive(name: str, value):
    """Raises unless every entry of ``value`` is finite and strictly positive."""
    return check_range(name, value, 0.0, low_open=True)


def check_size(name: str, value, size: int):
    """Raises unless ``value`` has exactly ``size`` entries."""
    if np.size(value) != size:
        raise ValueError(f"{name}={value!r} must have {size} entries, got {np.size(value)}")
    return value


def check_choice(name: str, value, choices):
    """Raises unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name}={value!r} is not one of {sorted(choices)}")
    return value


def check_positive_definite(name: str, matrix) -> np.ndarray:
    """Raises unless ``matrix`` is a finite, symmetric, positive-definite square matrix."""
    m = np.atleast_2d(check_finite(name, matrix))
    if m.shape[0] != m.shape[1] or not np.allclose(m, m.T):
        raise ValueError(f"{name}={matrix!r} must be a symmetric square matrix")
    if np.min(np.linalg.eigvalsh(m)) <= 0.0:
        raise ValueError(f"{name}={matrix!r} must be positive definite "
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


def check_duplicate_keys(text: str, source: str = "<string>") -> None:
    """Raises ``ValueError`` naming the first key that a YAML mapping repeats (YAML parsers keep
    the last one silently). Tags such as Drake's ``!Uniform`` are accepted as plain nodes."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def mapping(loader, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            if key in seen:
                line = key_node.start_mark.line + 1
                raise ValueError(f"{source}: duplicate key {key!r} (line {line})")
            seen.add(key)
        return loader.construct_mapping(node, deep=deep)

    def any_tag(loader, suffix, node):
        if isinstance(node, yaml.MappingNode):
            return mapping(loader, node)
        if isinstance(node, yaml.SequenceNode):
            return loader.construct_sequence(node)
        return loader.construct_scalar(node)

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    Loader.add_multi_constructor("!", any_tag)
    try:
        yaml.load(text, Loader=Loader)
    except yaml.YAMLError as err:
        raise ValueError(f"{source}: not valid YAML: {str(err).splitlines()[0]}") from None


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
    check_duplicate_keys(Path(filename).read_text() if filename is not None else data, str(src))
    try:
        mirror = yaml_load_typed(schema=_mutable_mirror(cls), filename=str(filename) if filename
                                 else None, data=data, child_name=child_name, defaults=base)
    except RuntimeError as err:
        raise ValueError(f"{src}: {err}") from None
    return _from_mirror(cls, mirror)
