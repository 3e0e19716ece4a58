"""The viewpoint policy a method uses (the paper's method and its baselines)."""

try:
    from recon.baselines import make_policy
except ImportError:                      # pragma: no cover  (transitional: baselines land separately)
    from recon.policies import CostWeightedPolicy, GreedyPolicy

    def make_policy(method: str, *, eta: float, seed: int):
        if method in ("ours", "worker-as-scout", "full"):
            return CostWeightedPolicy(eta)
        if method == "greedy":
            return GreedyPolicy()
        raise ValueError(f"unknown method {method!r}")

__all__ = ["make_policy"]
