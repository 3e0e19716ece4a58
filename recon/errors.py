"""Exceptions of the reconnaissance core: one root, specific subclasses built from fields."""

from __future__ import annotations


class ReconError(Exception):
    """Root of every error the core raises."""


class InvalidFootprint(ReconError):
    """A footprint with a non-positive or non-finite size."""

    def __init__(self, field: str, value: float):
        self.field = field
        self.value = value
        super().__init__(f"footprint {field} must be positive and finite, got {value!r}")


class OutOfMap(ReconError):
    """A position that lies outside the grid."""

    def __init__(self, what: str, x_m: float, y_m: float):
        self.what = what
        super().__init__(f"{what} at ({x_m:.3f}, {y_m:.3f}) m lies outside the map")


class NoPath(ReconError):
    """No path between two vertices of a graph (mirrors networkx.NetworkXNoPath)."""


class UncertifiedRoute(ReconError):
    """A route that failed the exact swept-footprint certification."""

    def __init__(self, segment: int, reason: str):
        self.segment = segment
        super().__init__(f"route segment {segment} is not certified: {reason}")
