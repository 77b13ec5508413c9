"""A small declarative schema for YAML mappings: one-line errors naming the file and the key."""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rig.errors import PlanError

REQUIRED = object()


@dataclass(frozen=True)
class Param:
    """One key of a mapping: kind (``float int str bool dict list``), default and bounds."""

    kind: type = float
    default: Any = REQUIRED
    min: float | None = None
    max: float | None = None
    positive: bool = False
    choices: tuple[str, ...] | None = None
    doc: str = ""


def check_mapping(
    spec: Any, params: Mapping[str, Param], *, source: str, where: str, error: type = PlanError
) -> dict[str, Any]:
    """Validate ``spec`` against ``params``; return a dict with defaults filled in.

    Every failure raises ``error`` with one line ``"{source}: {where}.{key}: expected ..., got ..."``.
    """
    if not isinstance(spec, Mapping):
        raise error(f"{source}: {where}: expected a mapping, got {type(spec).__name__}")
    out: dict[str, Any] = {}
    for key in spec:
        if key not in params:
            close = difflib.get_close_matches(str(key), list(params), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else f" (valid: {', '.join(sorted(params))})"
            raise error(f"{source}: {where}.{key}: unknown key{hint}")
    for key, param in params.items():
        path = f"{where}.{key}"
        if key not in spec:
            if param.default is REQUIRED:
                raise error(f"{source}: {path}: missing required key")
            out[key] = param.default
            continue
        out[key] = _check_value(spec[key], param, source=source, path=path, error=error)
    return out


def _check_value(value: Any, param: Param, *, source: str, path: str, error: type) -> Any:
    if param.kind is str:
        if not isinstance(value, str):
            raise error(f"{source}: {path}: expected a string, got {value!r}")
        if param.choices is not None and value not in param.choices:
            close = difflib.get_close_matches(value, param.choices, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise error(f"{source}: {path}: expected one of {', '.join(param.choices)}, got {value!r}{hint}")
        return value
    if param.kind is dict or param.kind is list:
        expected = Mapping if param.kind is dict else list
        if value is None and param.default is None:
            return None
        if not isinstance(value, expected):
            raise error(
                f"{source}: {path}: expected a {'mapping' if param.kind is dict else 'list'}, got {value!r}"
            )
        return value
    if param.kind is bool:
        if not isinstance(value, bool):
            raise error(f"{source}: {path}: expected true or false, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise error(f"{source}: {path}: expected a number, got {value!r}")
    if param.kind is int and not float(value).is_integer():
        raise error(f"{source}: {path}: expected an integer, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise error(f"{source}: {path}: expected a finite number, got {value!r}")
    if param.positive and number <= 0:
        raise error(f"{source}: {path}: expected a value > 0, got {value!r}")
    if param.min is not None and number < param.min:
        raise error(f"{source}: {path}: expected a value >= {param.min:g}, got {value!r}")
    if param.max is not None and number > param.max:
        raise error(f"{source}: {path}: expected a value <= {param.max:g}, got {value!r}")
    return int(number) if param.kind is int else number
