"""Name -> class registries (robot models, paths, formations, topologies, couplings)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from .errors import ConfigError, quote, suggest

T = TypeVar("T")


class Registry(Generic[T]):
    """A mapping from names to classes or factories that refuses duplicates.

    Parameters
    ----------
    kind : str
        What the registry holds, used in messages ("robot model").
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, T] = {}

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator registering ``obj`` under ``name``; a duplicate name is an error."""

        def deco(obj: T) -> T:
            if name in self._items:
                raise ValueError(f"{self.kind} {quote(name)} is already registered")
            self._items[name] = obj
            return obj

        return deco

    def get(self, name: str, field: str = "", source: str | None = None) -> T:
        """Look ``name`` up, raising :class:`ConfigError` with a suggestion if unknown."""
        try:
            return self._items[name]
        except (KeyError, TypeError):
            raise ConfigError(
                field or self.kind,
                name,
                f"allowed {self.kind}s: {', '.join(sorted(self._items))}",
                source,
                suggest(name, self._items),
            ) from None

    def names(self) -> list[str]:
        return sorted(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(sorted(self._items))

    def __len__(self) -> int:
        return len(self._items)
