"""JSON of typed results: every result type of rig is a frozen dataclass with ``to_json()``, the mapping
its file or ``--json`` output holds; :func:`jsonable` makes any such value JSON-safe.

JSON conventions (the files users and tests read): non-finite floats are written as ``null`` (JSON has
no NaN), complex numbers as ``[real, imag]``, numpy scalars and arrays as Python numbers and lists,
tuples as lists, mapping keys as strings, and a nested result as its own ``to_json()``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, ClassVar

import numpy as np


def jsonable(obj: Any) -> Any:
    """``obj`` made JSON-safe (module docstring): ``json.dumps(jsonable(x), allow_nan=False)`` works for
    every value a result holds."""
    if hasattr(obj, "to_json") and not isinstance(obj, type):
        return obj.to_json()
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, complex):
        return [jsonable(obj.real), jsonable(obj.imag)]
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj: Any, *, indent: int | None = None) -> str:
    """The JSON text of ``obj`` (a result, or values holding results): :func:`jsonable`, then
    ``json.dumps`` with ``allow_nan=False``, so no NaN or Infinity reaches a file or ``--json`` output;
    every JSON output of ``rig`` goes through here."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False)


class JsonFields:
    """Base of the frozen result dataclasses whose JSON is their fields, in order, under their own names
    (nested results by their ``to_json()``), the fields named in ``OPTIONAL`` left out when None; a result
    with another shape overrides :meth:`to_json`."""

    OPTIONAL: ClassVar[tuple[str, ...]] = ()

    def to_json(self) -> dict[str, Any]:
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        return {k: jsonable(v) for k, v in values.items() if v is not None or k not in self.OPTIONAL}
