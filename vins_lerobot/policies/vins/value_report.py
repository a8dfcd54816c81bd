"""V against the Monte-Carlo return on a set of states: the check the trainer, the learning curves and the
diagnostics share."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class ValueReport:
    """V on held-out expert states against their Monte-Carlo return G, and against V's bounds [v_min, v_max]."""

    mean_v: float
    mean_return: float
    bias: float  # mean(V - G), in steps
    min_v: float
    max_v: float
    v_min: float  # the lowest return possible
    q01: float  # V's 1st and 99th percentiles: a few extreme states are fitting noise, not divergence
    q99: float
    clipped: bool = True  # whether the policy's targets were clipped to [v_min, v_max]
    v_max: float = 0.0  # the highest return possible

    def out_of_bounds(self) -> str | None:
        """A plain-words warning when V's mean or 1st / 99th percentile leaves the range every return lies in
        by more than fitting noise (5% of the range, at least one step)."""
        slack = max(1.0, 0.05 * abs(self.v_min))
        if self.q01 >= self.v_min - slack and self.q99 <= self.v_max + slack and self.v_min <= self.mean_v <= self.v_max:
            return None
        fix = ("train with --policy.clip_targets=true --policy.ns_anchor=mc_return (the defaults)" if not self.clipped
               else "check the dataset's rewards (--policy.reward) and lower --policy.value_lr")
        return (f"V is outside [{self.v_min:g}, {self.v_max:g}], the range every return lies in (V's 1st-99th percentiles"
                f" {self.q01:.1f} to {self.q99:.1f}, mean {self.mean_v:.1f} against a mean return of {self.mean_return:.1f}):"
                f" the value function is diverging; {fix}")

    def line(self, where: str = "held-out expert states") -> str:
        return (f"V on {where}: mean {self.mean_v:.2f} (return {self.mean_return:.2f}, bias"
                f" {self.bias:+.2f} steps), range [{self.min_v:.2f}, {self.max_v:.2f}] (every return lies in [{self.v_min:g}, {self.v_max:g}])")


@torch.no_grad()
def value_report(policy, s: torch.Tensor, g: torch.Tensor, mc_return: torch.Tensor) -> ValueReport:
    """V(s, g) on normalised states against their returns."""
    v = policy.value(s, g)
    c = policy.config
    q01, q99 = torch.quantile(v.float(), torch.tensor([0.01, 0.99])).tolist()
    return ValueReport(float(v.mean()), float(mc_return.mean()), float((v - mc_return).mean()), float(v.min()),
                       float(v.max()), c.v_min, q01, q99, c.clip_targets, c.v_max)
