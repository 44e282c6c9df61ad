"""The point labels of a run's output (the ``label`` field of ``/tofnav/filtered``)."""

from __future__ import annotations

from enum import IntEnum


class Label(IntEnum):
    """Traversability of a point, as written in the label field (float32 of these values)."""

    NONE = 0
    GROUND = 1
    OBSTACLE = 2
    HOLE = 3
    OVERHEAD = 4


LABEL_NAMES: tuple[str, ...] = tuple(label.name.lower() for label in Label)
