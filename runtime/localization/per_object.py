"""Values computed once per object the localizer is handed again and again (a camera's
calibration, a rig's beacons, an LED pattern), not once per frame set.

Keyed by the object's identity, not its value: the objects are frozen dataclasses holding numpy
arrays, whose hash and equality would cost more than the value saves. An entry keeps its object
beside the value, so the object's id cannot be reused by another while the entry stands.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

T = TypeVar("T")


class PerObject(Generic[T]):
    """`get(obj, make, *extra)`: make() the first time for `obj` (and `extra`), the same value
    after; emptied when it holds more than `size` entries (a new rig, new objects)."""

    def __init__(self, size: int = 64):
        self._size = size
        self._entries: dict[tuple, tuple[object, T]] = {}

    def get(self, obj: object, make: Callable[[], T], *extra: Hashable) -> T:
        key = (id(obj), *extra)
        hit = self._entries.get(key)
        if hit is not None and hit[0] is obj:
            return hit[1]
        value = make()
        if len(self._entries) > self._size:
            self._entries.clear()
        self._entries[key] = (obj, value)
        return value
