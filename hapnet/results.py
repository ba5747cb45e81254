"""Results as frozen dataclasses, one JSON emitter, and the JSON Schema of each (pure).

Every ``--json`` a command prints is a result class with a ``SCHEMA`` name and version
(``hapnet.daemon-summary/2``); :func:`to_json` turns it into the printed object, with that name
as its first key, ``"schema"``. The same quantity has the same key in every result (``sent``,
``late``, ``min_margin_j``...), and floats are rounded to what they mean (:func:`rounded`): a
summary reports a measurement, not the float's last bits. :func:`json_schema` derives each
result's JSON Schema from its type hints; ``docs/schemas/`` holds them (written by
``python -m hapnet.cli.schemas docs/schemas``) and ``tests/test_results.py`` checks both the
files and every command's output against them.

Versioning: a key removed or changed in meaning is a new version; a key added is not.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any, Literal, TypeVar, Union

T = TypeVar("T")

SIGNIFICANT_DIGITS = 6
"""Floats are printed to six significant digits: finer than any quantity here is measured (an
energy to a µJ in a joule, a rate to a bit in a megabit), coarse enough to be read."""

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def rounded(value: float) -> float | None:
    """``value`` to :data:`SIGNIFICANT_DIGITS`; None for NaN and infinities (JSON has none)."""
    if not math.isfinite(value):
        return None
    return float(f"{value:.{SIGNIFICANT_DIGITS}g}")


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return rounded(value)
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "item"):  # a numpy scalar
        return _plain(value.item())
    if hasattr(value, "tolist"):  # a numpy array
        return _plain(value.tolist())
    raise TypeError(f"cannot put {type(value).__name__} into a result")


def to_json(result: Any) -> dict[str, Any]:
    """The printed object of a result: ``{"schema": ..., **fields}``."""
    schema = getattr(type(result), "SCHEMA", None)
    if not isinstance(schema, str):
        raise TypeError(f"{type(result).__name__} is not a top-level result (no SCHEMA)")
    body = _plain(result)
    assert isinstance(body, dict)
    return {"schema": schema, **body}


def from_json(cls: type[T], data: Mapping[str, Any]) -> T:
    """The result a printed object came from (``schema`` checked when ``cls`` has one): what
    reads another process's ``--json`` (``hapnet lab``, benchmarks) gets types back."""
    schema = getattr(cls, "SCHEMA", None)
    if isinstance(schema, str) and data.get("schema") != schema:
        raise ValueError(f"expected a {schema} object, got {data.get('schema')!r}")
    return typed(cls, data)


def typed(cls: type[T], data: Mapping[str, Any]) -> T:
    """``data`` (a printed object's shape) as the dataclass ``cls``, every field checked."""
    value = _typed(cls, data)
    assert isinstance(value, cls)
    return value


def _typed(hint: Any, value: Any) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is Annotated:
        return _typed(args[0], value)
    if origin is Literal:
        if value not in args:
            raise ValueError(f"{value!r} is not one of {args}")
        return value
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arm in (a for a in args if a is not type(None)):
            try:
                return _typed(arm, value)
            except (ValueError, TypeError, KeyError) as exc:
                errors.append(str(exc))
        raise ValueError("; ".join(errors))
    if hint is float:
        return math.nan if value is None else float(value)
    if hint in (int, str, bool):
        if not isinstance(value, hint) or (hint is int and isinstance(value, bool)):
            raise TypeError(f"{value!r} is not {hint.__name__}")
        return value
    if hint is Any or hint is object:
        return value
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return hint(value)
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        if not isinstance(value, Mapping):
            raise TypeError(f"{hint.__name__} from {type(value).__name__}")
        hints = typing.get_type_hints(hint, include_extras=True)
        names = {f.name for f in dataclasses.fields(hint)}
        extra = set(value) - names - {"schema"}
        if extra:
            raise KeyError(f"{hint.__name__} has no {sorted(extra)}")
        return hint(**{n: _typed(hints[n], value[n]) for n in names})
    if origin is tuple:
        return tuple(_typed(args[0], v) for v in value)
    if origin is list:
        return [_typed(args[0], v) for v in value]
    if origin in (dict, Mapping):
        return {k: _typed(args[1], v) for k, v in value.items()}
    raise TypeError(f"cannot read {hint!r}")


# --- JSON Schema from the type hints --------------------------------------------------------


def _schema_of(hint: Any, defs: dict[str, Any]) -> dict[str, Any]:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin is Annotated:  # Annotated[T, "what it means"]: T, described
        docs = [a for a in args[1:] if isinstance(a, str)]
        inner = _schema_of(args[0], defs)
        return {**inner, "description": docs[0]} if docs else inner
    if hint is type(None):
        return {"type": "null"}
    if hint is bool:
        return {"type": "boolean"}
    if hint is int:
        return {"type": "integer"}
    if hint is float:
        return {"type": ["number", "null"]}  # NaN and infinities print as null
    if hint is str:
        return {"type": "string"}
    if hint is Any or hint is object:
        return {}
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return {"enum": [m.value for m in hint]}
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        name = hint.__name__
        if name not in defs:
            defs[name] = {}  # recursion guard
            defs[name] = _object_schema(hint, defs)
        return {"$ref": f"#/$defs/{name}"}
    if origin is Literal:
        return {"enum": list(args)}
    if origin in (Union, types.UnionType):
        return {"anyOf": [_schema_of(a, defs) for a in args]}
    if origin in (list, tuple) or origin is typing.Sequence:
        items = args[0] if args else Any
        return {"type": "array", "items": _schema_of(items, defs)}
    if origin in (dict, Mapping) or origin is typing.Mapping:
        value = args[1] if len(args) == 2 else Any
        return {"type": "object", "additionalProperties": _schema_of(value, defs)}
    raise TypeError(f"no JSON Schema for {hint!r}")


def _object_schema(cls: type, defs: dict[str, Any]) -> dict[str, Any]:
    hints = typing.get_type_hints(cls, include_extras=True)
    fields = dataclasses.fields(cls)
    properties = {f.name: _schema_of(hints[f.name], defs) for f in fields}
    schema: dict[str, Any] = {
        "type": "object",
        "properties": properties,
        "required": [f.name for f in fields],
        "additionalProperties": False,
    }
    if cls.__doc__:
        schema["description"] = " ".join(cls.__doc__.split())
    return schema


def json_schema(cls: type) -> dict[str, Any]:
    """The JSON Schema (2020-12) of what :func:`to_json` prints for ``cls``."""
    name = getattr(cls, "SCHEMA", None)
    if not isinstance(name, str):
        raise TypeError(f"{cls.__name__} has no SCHEMA")
    defs: dict[str, Any] = {}
    body = _object_schema(cls, defs)
    body["properties"] = {"schema": {"const": name}, **body["properties"]}
    body["required"] = ["schema", *body["required"]]
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "title": name,
        **body,
        "$defs": defs,
    }


def schema_file(name: str) -> str:
    """The file name of a schema in ``docs/schemas`` (``hapnet.simulate/1`` →
    ``hapnet.simulate.v1.json``)."""
    base, _, version = name.partition("/")
    return f"{base}.v{version}.json"


@dataclass(frozen=True, slots=True)
class Spread:
    """Smallest, mean and largest of a series (per-second bit rates)."""

    min: float
    mean: float
    max: float


@dataclass(frozen=True, slots=True)
class Percentiles:
    """p50, p99 and max of a distribution (null when nothing was measured)."""

    p50: float | None
    p99: float | None
    max: float | None

    @staticmethod
    def of(values: Mapping[str, float | None]) -> Percentiles:
        """From a ``{"p50", "p99", "max"}`` mapping (``LogHistogram.percentiles``)."""
        return Percentiles(values["p50"], values["p99"], values["max"])
