"""Exceptions of the simulation layer: one root, specific subclasses built from fields."""

from __future__ import annotations


class SimError(Exception):
    """Root of every error the simulation layer raises."""


class MapLoadError(SimError):
    """A map file (map_server YAML + image, or MovingAI ``.map``) that cannot be loaded."""


class ScenarioError(SimError):
    """An invalid scenario file, reported as ``<path>: <field>: <reason>`` on one line.

    Parameters
    ----------
    path : str
        The scenario file as the user named it (or a label such as ``"mission"``).
    field : str
        Dotted field name, e.g. ``scout.footprint.radius`` or ``goals[1]``.
    reason : str
        What is wrong, e.g. ``must be positive, got -0.3``.
    """

    def __init__(self, path: str, field: str, reason: str):
        self.path = str(path)
        self.field = field
        self.reason = reason
        super().__init__(f"{self.path}: {field}: {reason}")

    def __reduce__(self):
        # Rebuild from the fields, so the error survives pickling (multiprocessing, pytest-xdist).
        return (type(self), (self.path, self.field, self.reason))


class MotionError(SimError):
    """A scout motion that would collide with the ground-truth obstacles."""
