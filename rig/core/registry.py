"""One small table type for the plural things of rig, in the manner of python-can's interface table
(``can/interfaces/__init__.py``): an entry is a name bound either to an object or, lazily, to
``(module, attribute)``, imported the first time the name is asked for. An unknown name raises one line
that lists the valid names (and the closest one).

Used for model element types (:data:`rig.model.elements.ELEMENTS`), diagnosis effects
(:data:`rig.diagnose.effects.EFFECTS`), excitation signals (:data:`rig.controller.signals.SIGNALS`),
import formats (:data:`rig.io.formats.FORMATS`), manoeuvres (:data:`rig.track.manoeuvre.MANOEUVRES`) and
differentials (:data:`rig.track.diff.DIFFERENTIALS`).
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from rig.errors import ConfigError, RigError

T = TypeVar("T")


class Registry(Generic[T]):
    """Names -> objects, in registration order; lazy entries are imported on first use.

    ``what`` names one entry in messages ("element type"), ``plural`` the list ("types"; default
    ``what + "s"``), ``key`` the attribute a decorated class is registered under (``name``).
    """

    def __init__(
        self,
        what: str,
        *,
        plural: str | None = None,
        key: str = "name",
        error: type[RigError] = ConfigError,
    ) -> None:
        self.what = what
        self.plural = plural or f"{what}s"
        self.key = key
        self.error = error
        self._lazy: dict[str, tuple[str, str]] = {}
        self._loaded: dict[str, T] = {}
        self._order: list[str] = []

    def _add(self, name: str) -> None:
        if name in self._order:
            raise ValueError(f"{self.what} {name!r} is registered twice")
        self._order.append(name)

    def add_lazy(self, name: str, module: str, attribute: str) -> None:
        """Bind ``name`` to ``module.attribute``, imported when first asked for."""
        self._add(name)
        self._lazy[name] = (module, attribute)

    def add(self, name: str, obj: T) -> T:
        """Bind ``name`` to ``obj`` (which may replace a lazy entry of the same name once it is loaded)."""
        if name in self._lazy and self._lazy[name] == (getattr(obj, "__module__", ""), _qualname(obj)):
            self._loaded[name] = obj
            return obj
        self._add(name)
        self._loaded[name] = obj
        return obj

    def register(self, obj: T) -> T:
        """Class decorator: bind the class under its ``key`` attribute (e.g. ``type_name``)."""
        name = getattr(obj, self.key, "")
        if not name:
            raise TypeError(f"{obj!r} needs a non-empty {self.key!r} to be registered as a {self.what}")
        return self.add(name, obj)

    def get(self, name: object, *, where: str = "") -> T:
        """The entry called ``name``; ``error`` naming ``where`` and the valid names otherwise."""
        if isinstance(name, str) and name in self._loaded:
            return self._loaded[name]
        if isinstance(name, str) and name in self._lazy:
            module, attribute = self._lazy[name]
            obj = importlib.import_module(module)
            for part in attribute.split("."):
                obj = getattr(obj, part)
            self._loaded[name] = obj  # type: ignore[assignment]
            return obj  # type: ignore[return-value]
        raise self.error(self.unknown(name, where=where))

    def unknown(
        self,
        name: object,
        *,
        where: str = "",
        among: Callable[[str], bool] | None = None,
        qualifier: str = "",
    ) -> str:
        """The one-line message for an unknown ``name``: ``among`` narrows the valid names listed and
        ``qualifier`` names that subset (``"wheelpan"``: "unknown wheelpan signal ...; valid wheelpan
        signals: ...")."""
        valid = [n for n in self._order if among is None or among(n)]
        guess = difflib.get_close_matches(str(name), valid, n=1)
        hint = f" (did you mean {guess[0]!r}?)" if guess else ""
        prefix = f"{qualifier} " if qualifier else ""
        text = f"unknown {prefix}{self.what} {name!r}{hint}; valid {prefix}{self.plural}: {', '.join(valid)}"
        return f"{where}: {text}" if where else text

    def names(self) -> tuple[str, ...]:
        """Every name, in registration order (nothing is imported)."""
        return tuple(self._order)

    def items(self) -> Iterator[tuple[str, T]]:
        """``(name, entry)`` pairs, loading lazy entries."""
        for name in self._order:
            yield name, self.get(name)

    def values(self) -> Iterator[T]:
        for _, obj in self.items():
            yield obj

    def __contains__(self, name: object) -> bool:
        return name in self._order

    def __iter__(self) -> Iterator[str]:
        return iter(self._order)

    def __len__(self) -> int:
        return len(self._order)

    def __getitem__(self, name: str) -> T:
        return self.get(name)

    def __repr__(self) -> str:
        return f"Registry({self.what!r}: {', '.join(self._order)})"


def _qualname(obj: object) -> str:
    return getattr(obj, "__qualname__", "")
