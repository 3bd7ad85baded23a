"""A small per-process cache of objects that are costly to build (compiled predictors, guidance
contexts, engine designs): the guidance modules' one pattern, written once."""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any

__all__ = ["BoundedCache"]


class BoundedCache:
    """A dict of built objects that empties itself when it holds more than ``size`` entries.

    A Monte Carlo worker flies many samples of a few designs: the few keys stay, and a long
    process that meets many designs (a sweep) does not keep them all.
    """

    def __init__(self, size: int = 8) -> None:
        self.size = int(size)
        self._items: dict = {}

    def get(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """The object of ``key``, built by ``build()`` (and kept) on the first request."""
        value = self._items.get(key)
        if value is None:
            if len(self._items) > self.size:
                self._items.clear()
            value = self._items[key] = build()
        return value

    def clear(self) -> None:
        """Forget every object."""
        self._items.clear()

    def __len__(self) -> int:
        return len(self._items)
