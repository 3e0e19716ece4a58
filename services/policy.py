"""The viewpoint policy a method uses (the paper's method and its baselines)."""

from recon.baselines import METHODS, make_policy

__all__ = ["METHODS", "make_policy"]
