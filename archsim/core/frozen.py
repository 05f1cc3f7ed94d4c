"""Frozen state values used as cache keys: their hash made once.

The GL state the units read is frozen dataclasses (a lighting, its lights and materials, a draw call's
fragment state), and each is a key of some cache (the eye memo, the packed lights, the outcome tables,
the state codes) looked up at every draw call. A frozen dataclass's generated __hash__ hashes every
field at every call, a few microseconds for a state of nested tuples; hashed_once keeps the value.
And the copies made of state values and records per command (shallow_copy).
"""

from __future__ import annotations

import dataclasses
import functools


def hashed_once(self) -> int:
    """A frozen dataclass's __hash__ (its fields' hash, as the generated one), made once and kept on the
    object; assign it in the class body (`__hash__ = hashed_once`: dataclass keeps an explicit one)."""
    h = self.__dict__.get("_hash")
    if h is None:
        h = hash(tuple(map(self.__dict__.__getitem__, field_names(type(self)))))
        object.__setattr__(self, "_hash", h)
    return h


@functools.cache
def field_names(cls) -> tuple[str, ...]:
    """A dataclass's field names, made once (dataclasses.fields builds its tuple anew at every call): the
    hash's fields here, a work record's counters (stats)."""
    return tuple(f.name for f in dataclasses.fields(cls))


def shallow_copy(obj):
    """copy.copy of a plain object (its state its __dict__: no __copy__, no slots): a new object of its
    type with the same attribute values, made without copy's protocol (a GL state: 1.3 us against 4.3;
    a work record: five times faster)."""
    out = object.__new__(type(obj))
    out.__dict__.update(obj.__dict__)
    return out
