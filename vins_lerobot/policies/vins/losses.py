"""Every VINS loss, in the paper's notation (Luo, Xu, Ma, ICLR 2020, Algorithm 2), in one place (L_bc is BC's own,
defined with the BC policy and imported here).

Shapes: batch first; values V are (B,), states (B, D), actions (B, m).
"""

from __future__ import annotations

import torch
from torch import Tensor

from vins_lerobot.policies.bc.modeling_bc import bc_loss  # noqa: F401  L_bc: BC's own loss trains VINS's prior


def model_loss(m_sa: Tensor, s_next: Tensor, mask: Tensor | None = None) -> Tensor:
    """Dynamics: L_model = ||M(s, a) - s'||_2, the l2 norm (not its square), averaged over real transitions."""
    err = torch.linalg.vector_norm(m_sa - s_next, dim=-1)
    return _masked_mean(err, mask)


def td_loss(v_s: Tensor, r: Tensor, v_target_s_next: Tensor, terminal: Tensor, gamma: float,
            v_min: float | None = None, v_max: float = 0.0) -> Tensor:
    """Value, TD part: L_td = (r + gamma V_target(s') - V(s))^2, with no bootstrap from terminal s'.

    With v_min, the target is clipped to [v_min, v_max], the range every return lies in ([-H, 0] for r in [-1, 0]).
    """
    target = r + gamma * (1.0 - terminal.float()) * v_target_s_next
    if v_min is not None:
        target = target.clamp(v_min, v_max)
    return torch.mean((target.detach() - v_s) ** 2)


def negative_sampling_loss(v_s_tilde: Tensor, anchor: Tensor, dist: Tensor, lam: float,
                           v_min: float | None = None, v_max: float = 0.0) -> Tensor:
    """Value, negative sampling: L_ns = (anchor(s) - lambda ||s - s~|| - V(s~))^2.

    The paper's anchor is V_target(s); the alternative is the Monte-Carlo return G(s) of the demonstration.
    With v_min, the anchor is clipped to [v_min, v_max] first, as the TD target is.
    """
    if v_min is not None:
        anchor = anchor.clamp(v_min, v_max)
    target = anchor - lam * dist
    return torch.mean((target.detach() - v_s_tilde) ** 2)


def action_negative_sampling_loss(v_m_neg: Tensor, v_target_m: Tensor, margin: Tensor) -> Tensor:
    """Value, negatives at the search's scale (not in the paper): L_ans = (V_target(M(s, a)) - margin(delta)
    - V(M(s, a + delta)))^2, the next state M predicts for an action the search might take worth less than the
    demonstration action's by a margin growing with ||delta||."""
    return torch.mean(((v_target_m - margin).detach() - v_m_neg) ** 2)


def value_aware_model_loss(v_m_sa: Tensor, v_s_next: Tensor) -> Tensor:
    """Dynamics, value-aware (not in the paper; VINS+RL's option): L_vm = (V(M(s, a)) - V(s'))^2, M's prediction
    judged by what the search scores it with, so M's capacity goes where V reads."""
    return torch.mean((v_s_next.detach() - v_m_sa) ** 2)


def monte_carlo_value_loss(v_s: Tensor, mc_return: Tensor) -> Tensor:
    """Monte-Carlo regression on demonstration states: L_mc = (G(s) - V(s))^2 (not in the paper; an option).

    G(s_t) = sum_k gamma^k r_{t+k} over the rest of s_t's episode (`policies/transitions.py: return_to_go`)."""
    return torch.mean((mc_return.detach() - v_s) ** 2)


def value_loss(l_td: Tensor, l_ns: Tensor | None, mu: float) -> Tensor:
    """Total value loss: L_td + mu L_ns (L_td alone without negative sampling, the "w/o NS" ablation)."""
    return l_td if l_ns is None else l_td + mu * l_ns


def _masked_mean(x: Tensor, mask: Tensor | None) -> Tensor:
    if mask is None:
        return x.mean()
    mask = mask.float()
    return (x * mask).sum() / mask.sum().clamp(min=1.0)
