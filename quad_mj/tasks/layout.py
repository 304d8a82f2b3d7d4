"""Named fields of a flat vector: the one way the package declares an array layout.

A :class:`Layout` is an ordered tuple of fields, each a name and a shape (``()`` for a scalar,
an int ``n`` for ``(n,)``); the field's entries follow one another in the vector in that order.
The observation (:func:`quad_mj.tasks.task.observation_layout_for`), the plant draw
(:data:`quad_mj.tasks.sim2real.PLANT_STATE`) and the privileged state
(:func:`quad_mj.envs.core.privileged_layout`) are declared as layouts; their writers
:meth:`~Layout.pack` the parts by name and their readers :meth:`~Layout.split` or
:meth:`~Layout.slice` them by name, so a size is never summed by hand and a reader follows the
declaration when it changes.

Iterating a layout gives ``(name, size)`` pairs, the form the layouts had before they were
objects.
"""

from __future__ import annotations

import math
from typing import Iterator, Mapping

import numpy as np

Shape = tuple[int, ...]


class Layout:
    """An ordered, frozen set of named fields of a vector (see the module's docstring).

    ``Layout(("position_error", 3), ("euler", 3))``; ``Layout(("mass", ()), ("inertia", 3))``.
    Names are unique identifiers; every dimension of a shape is >= 1.
    """

    __slots__ = ("fields", "size", "_slices", "_plan")

    fields: tuple[tuple[str, Shape], ...]
    """(name, shape) of each field, in order."""
    size: int
    """The vector's length: the fields' sizes summed."""

    def __init__(self, *fields: tuple[str, int | tuple[int, ...]]):
        normalized, slices, plan, at = [], {}, [], 0
        for field in fields:
            try:
                name, shape = field
            except (TypeError, ValueError):
                raise ValueError(f"Layout: a field is (name, shape), got {field!r}") from None
            if not isinstance(name, str) or not name.isidentifier():
                raise ValueError(f"Layout: a field's name must be an identifier, got {name!r}")
            if name in slices:
                raise ValueError(f"Layout: field {name!r} is declared twice")
            shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
            if not all(isinstance(d, (int, np.integer)) and not isinstance(d, bool) and d >= 1 for d in shape):
                raise ValueError(f"Layout: field {name!r} needs a shape of whole numbers >= 1, got {shape!r}")
            shape = tuple(int(d) for d in shape)
            n = math.prod(shape)
            normalized.append((name, shape))
            slices[name] = slice(at, at + n)
            plan.append((name, slices[name], shape, n))
            at += n
        object.__setattr__(self, "fields", tuple(normalized))
        object.__setattr__(self, "size", at)
        object.__setattr__(self, "_slices", slices)
        object.__setattr__(self, "_plan", tuple(plan))

    def __setattr__(self, name, value):
        raise AttributeError("a Layout is frozen")

    __delattr__ = __setattr__

    def __reduce__(self):
        return Layout, self.fields          # pickle and copy rebuild it (it has no settable state)

    # ---- what it declares ----------------------------------------------------------------------

    @property
    def names(self) -> tuple[str, ...]:
        """The fields' names, in order."""
        return tuple(name for name, _ in self.fields)

    def shape(self, name: str) -> Shape:
        """The shape of field ``name``."""
        return dict(self.fields)[self._known(name)]

    def slice(self, name: str) -> slice:
        """Where field ``name`` lies in the vector (its last axis)."""
        return self._slices[self._known(name)]

    @property
    def slices(self) -> dict[str, slice]:
        """Every field by name -> its slice, in order."""
        return dict(self._slices)

    def _known(self, name: str) -> str:
        if name not in self._slices:
            raise KeyError(f"no field {name!r} in the layout (fields: {', '.join(self.names)})")
        return name

    def __contains__(self, name) -> bool:
        return name in self._slices

    def __iter__(self) -> Iterator[tuple[str, int]]:
        """``(name, size)`` of each field, in order."""
        return ((name, n) for name, _, _, n in self._plan)

    def __add__(self, other: "Layout") -> "Layout":
        """This layout's fields, then ``other``'s."""
        if not isinstance(other, Layout):
            return NotImplemented
        return Layout(*self.fields, *other.fields)

    def select(self, *names: str) -> "Layout":
        """The layout of fields ``names`` only (each must be here), in this layout's order."""
        for name in names:
            self._known(name)
        return Layout(*(field for field in self.fields if field[0] in names))

    def __eq__(self, other) -> bool:
        return isinstance(other, Layout) and self.fields == other.fields

    def __hash__(self) -> int:
        return hash(self.fields)

    def __repr__(self) -> str:
        return "Layout(" + ", ".join(f"{name}={shape}" for name, shape in self.fields) + f"; size {self.size})"

    # ---- reading and writing vectors -----------------------------------------------------------

    def split(self, vector) -> dict[str, np.ndarray]:
        """A vector (..., size) by field: name -> (..., *shape), views of ``vector`` where it is an
        array."""
        v = np.asarray(vector)
        if v.shape[-1:] != (self.size,):
            raise ValueError(f"Layout.split: expected a last axis of {self.size} ({', '.join(self.names)}), "
                             f"got shape {v.shape}")
        batch = v.shape[:-1]
        return {name: v[..., s].reshape(batch + shape) for name, s, shape, _ in self._plan}

    def pack(self, parts: Mapping | None = None, /, *, out: np.ndarray | None = None, dtype=None,
             **named) -> np.ndarray:
        """The vector (..., size) of the fields given by name (``parts`` and/or keywords; every
        field, no other), each (..., *shape) or (..., size of the field). The leading axes
        broadcast; written into ``out`` when given (each part cast to its dtype), else into a new
        array of ``dtype`` (by default the parts' common type)."""
        given = named if parts is None else parts if not named else {**parts, **named}
        if given.keys() != self._slices.keys():
            missing = [n for n in self.names if n not in given]
            extra = [n for n in given if n not in self._slices]
            raise ValueError(f"Layout.pack needs exactly the fields {list(self.names)}"
                             + (f"; missing {missing}" if missing else "")
                             + (f"; not in the layout {extra}" if extra else ""))
        if out is not None:
            if out.shape[-1:] != (self.size,):
                raise ValueError(f"Layout.pack: out needs a last axis of {self.size}, got shape {out.shape}")
            for name, s, shape, n in self._plan:
                out[..., s] = _flat(name, given[name], shape, n)
            return out
        flat = [(s, _flat(name, given[name], shape, n)) for name, s, shape, n in self._plan]
        batch = np.broadcast_shapes(*(a.shape[:-1] for _, a in flat))
        out = np.empty(batch + (self.size,), dtype if dtype is not None else np.result_type(*(a for _, a in flat)))
        for s, a in flat:
            out[..., s] = a
        return out


def _flat(name: str, a, shape: Shape, n: int) -> np.ndarray:
    """Part ``a`` of field ``name`` as (..., n): given as (..., *shape) or, for a field of two or
    more axes, as (..., n) already."""
    if type(a) is not np.ndarray:
        a = np.asarray(a)
    k = len(shape)
    if k == 1 and a.ndim and a.shape[-1] == n:          # the common case: (..., n) as it is
        return a
    if a.ndim >= k and a.shape[a.ndim - k:] == shape:
        return a.reshape(a.shape[:a.ndim - k] + (n,))
    if k > 1 and a.ndim >= 1 and a.shape[-1] == n:
        return a
    raise ValueError(f"Layout.pack: field {name!r} has shape {shape}" + (f" (or {n} flat)" if k > 1 else "")
                     + f", got an array of shape {a.shape}")
