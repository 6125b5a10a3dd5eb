"""The schema engine: fields that carry their unit, range, choices, description and source in their metadata;
validation and coercion read off those declarations (``build_dataclass``), so error messages, ``marl-mec scenario show``
and the generated configuration reference all come from one place. Also the YAML reader every file goes through.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import field, fields, is_dataclass
from types import UnionType
from typing import Any, TypeVar, Union, get_args, get_origin, get_type_hints

import yaml


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the field, the value and what is allowed."""


# --------------------------------------------------------------------------------------------------- YAML
class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e6`` and ``-3e-21`` as floats (YAML 1.1 wants ``1.0e+6``)."""


_FLOAT_RE = re.compile(
    r"^[-+]?(?:[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?|\.[0-9_]+(?:[eE][-+]?[0-9]+)?"
    r"|[0-9][0-9_]*[eE][-+]?[0-9]+|\.inf|\.Inf|\.INF|\.nan|\.NaN|\.NAN|[-+]\.inf|[-+]\.Inf|[-+]\.INF)$"
)
_Loader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
for _ch in list("-+0123456789."):
    _Loader.yaml_implicit_resolvers[_ch] = [
        (tag, rx) for tag, rx in _Loader.yaml_implicit_resolvers.get(_ch, []) if tag != "tag:yaml.org,2002:float"
    ]
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789."))


def yaml_load(text: str) -> Any:
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass


# ------------------------------------------------------------------------------------------------- fields
def param(
    default: Any,
    *,
    unit: str = "",
    doc: str = "",
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: Sequence[Any] | None = None,
    source: str = "",
    keys: Sequence[str] | None = None,
) -> Any:
    """A dataclass field with its unit, range and description attached (``keys``: a mapping field's allowed keys;
    ``choices`` and the range apply to every element of a list or mapping)."""
    meta = dict(
        unit=unit, doc=doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, choices=choices, source=source, keys=keys
    )
    if isinstance(default, list):
        raise TypeError("use tuples for sequence defaults")
    if isinstance(default, dict):
        return field(default_factory=lambda: dict(default), metadata=meta)
    return field(default=default, metadata=meta)


def _range_text(meta: Mapping[str, Any]) -> str:
    if meta.get("choices"):
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "(" if meta.get("lo_open") else "["
    right = ")" if meta.get("hi_open") else "]"
    lo_t = "-inf" if lo is None else f"{lo:g}"
    hi_t = "inf" if hi is None else f"{hi:g}"
    if lo is None:
        left = "("
    if hi is None:
        right = ")"
    return f"{left}{lo_t}, {hi_t}{right}"


def _check_number(name: str, value: Any, kind: type, meta: Mapping[str, Any]) -> float | int:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name}: expected a {kind.__name__}, got {value!r} ({type(value).__name__})")
    if kind is int and not isinstance(value, int):
        if not float(value).is_integer():
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
        value = int(value)
    if kind is float:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{name}: must be finite, got {value!r}")
    lo, hi = meta.get("lo"), meta.get("hi")
    bad = (lo is not None and (value < lo or (meta.get("lo_open") and value == lo))) or (
        hi is not None and (value > hi or (meta.get("hi_open") and value == hi))
    )
    if bad:
        raise ConfigError(f"{name}: {value!r} is out of range; allowed {_range_text(meta)}")
    return value


def _coerce(name: str, value: Any, hint: Any, meta: Mapping[str, Any]) -> Any:
    """Check ``value`` against the field's type and range; returns it in canonical form (tuples)."""
    choices = meta.get("choices")
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {value!r}")
        if choices and value not in choices:
            close = difflib.get_close_matches(value, [str(c) for c in choices], n=3)
            hint_t = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ConfigError(f"{name}: {value!r} is not allowed; allowed {_range_text(meta)}{hint_t}")
        return value
    if hint in (int, float):
        return _check_number(name, value, hint, meta)
    origin, args = get_origin(hint), get_args(hint)
    if origin in (Union, UnionType) and type(None) in args:  # X | None: a study file's optional section
        if value is None:
            return None
        return _coerce(name, value, next(a for a in args if a is not type(None)), meta)
    if is_dataclass(hint):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{name}: expected a mapping of settings, got {value!r}")
        return build_dataclass(hint, value, f"{name}.")  # type: ignore[arg-type]
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:  # tuple[X, ...]: a YAML list
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{name}: expected a list, got {value!r}")
        return tuple(_coerce(f"{name}[{i}]", v, args[0], meta) for i, v in enumerate(value))
    if origin is dict:  # dict[str, X]: a YAML mapping
        if not isinstance(value, Mapping):
            raise ConfigError(f"{name}: expected a mapping, got {value!r}")
        keys = meta.get("keys")
        for k in value:
            if keys is not None and k not in keys:
                close = difflib.get_close_matches(str(k), [str(c) for c in keys], n=3)
                hint_t = f" (did you mean {', '.join(close)}?)" if close else ""
                raise ConfigError(f"{name}.{k}: unknown key; allowed {', '.join(map(str, keys))}{hint_t}")
        return {str(k): _coerce(f"{name}.{k}", v, args[1], meta) for k, v in value.items()}
    text = str(hint)
    if text.startswith("tuple[float, float]") or text == "tuple[float, float]":
        return _check_pair(name, value, meta)
    if "tuple[tuple[float, float, float]" in text:
        if not isinstance(value, list | tuple) or len(value) == 0:
            raise ConfigError(f"{name}: expected a non-empty list of [x, y, z] positions, got {value!r}")
        return tuple(_check_vec3(f"{name}[{i}]", v, meta) for i, v in enumerate(value))
    if text.startswith("tuple[float, float, float]"):
        return _check_vec3(name, value, meta)
    raise TypeError(f"no validator for field {name} of type {hint}")  # pragma: no cover - programming error


def _check_pair(name: str, value: Any, meta: Mapping[str, Any]) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ConfigError(f"{name}: expected a range [low, high], got {value!r}")
    lo = _check_number(f"{name}[0]", value[0], float, meta)
    hi = _check_number(f"{name}[1]", value[1], float, meta)
    if not lo < hi:
        raise ConfigError(f"{name}: range {[lo, hi]} is empty or reversed; need low < high")
    return (float(lo), float(hi))


def _check_vec3(name: str, value: Any, meta: Mapping[str, Any]) -> tuple[float, float, float]:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise ConfigError(f"{name}: expected a position [x, y, z] in metres, got {value!r}")
    return tuple(float(_check_number(f"{name}[{i}]", v, float, meta)) for i, v in enumerate(value))  # type: ignore[return-value]


T = TypeVar("T")


def build_dataclass(cls: type[T], data: Mapping[str, Any] | None, prefix: str) -> T:
    data = dict(data or {})
    hints = get_type_hints(cls)
    names = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = [k for k in data if k not in names]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(str(key), list(names), n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(prefix + c for c in close)}?" if close else ""
        raise ConfigError(f"{prefix}{key}: unknown key{hint} (valid keys: {', '.join(names)})")
    kwargs: dict[str, Any] = {}
    for fname, f in names.items():
        if fname not in data:
            continue
        hint = hints[fname]
        if is_dataclass(hint):
            sub = data[fname]
            if sub is not None and not isinstance(sub, Mapping):
                raise ConfigError(f"{prefix}{fname}: expected a mapping of settings, got {sub!r}")
            kwargs[fname] = build_dataclass(hint, sub, f"{prefix}{fname}.")  # type: ignore[arg-type]
        else:
            kwargs[fname] = _coerce(prefix + fname, data[fname], hint, f.metadata)
    obj = cls(**kwargs)
    validate = getattr(obj, "_validate", None)
    if validate is not None:
        validate(prefix)
    return obj


def _plain(value: Any) -> Any:
    if is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """Plain dict/list form of a config, as YAML writes it."""
    return _plain(cfg)  # type: ignore[no-any-return]


def describe_fields(obj: Any, prefix: str = "") -> list[tuple[str, Any, str, str, str]]:
    """Rows ``(dotted name, value, unit, allowed range, description (source))`` for display."""
    rows: list[tuple[str, Any, str, str, str]] = []
    for f in fields(obj):
        value = getattr(obj, f.name)
        if is_dataclass(value):
            rows.extend(describe_fields(value, f"{prefix}{f.name}."))
            continue
        meta = f.metadata
        doc = meta.get("doc", "")
        if meta.get("source"):
            source = str(meta["source"]).strip("[]")  # written "[decision]" or "paper": shown once, in parentheses
            doc = f"{doc} ({source})" if doc else f"({source})"
        rng = (
            ""
            if isinstance(value, bool)
            else _range_text(meta)
            if (meta.get("choices") or meta.get("lo") is not None or meta.get("hi") is not None)
            else ""
        )
        rows.append((prefix + f.name, _plain(value), meta.get("unit", ""), rng, doc))
    return rows
