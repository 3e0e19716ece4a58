"""Ternary cell values, as nav_msgs/OccupancyGrid: -1 unknown, 0 free, 100 occupied. A module of its own, so the
wire format and the map loaders share them without the grid code (and scipy)."""

from __future__ import annotations

import numpy as np

__all__ = ["FREE", "OCCUPIED", "UNKNOWN"]

UNKNOWN = np.int8(-1)
FREE = np.int8(0)
OCCUPIED = np.int8(100)
