"""Diagnostics of a vins checkpoint on held-out expert transitions: where VINS wins or loses.

Everything is measured on a dataset the policy was not trained on (make one with make_demos and a
fresh --seed), in the policy's normalised units unless a name says metres.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

from vins_lerobot.checkpoints import load_policy
from vins_lerobot.data.check import require_complete_dataset
from vins_lerobot.policies.transitions import DatasetTransitions
from vins_lerobot.policies.vins.value_report import value_report


def dim_groups(state_names: list[str]) -> "OrderedDict[str, list[int]]":
    """grip_pos_x, grip_pos_y, ... -> {"grip_pos": [0, 1, ...]}."""
    groups: OrderedDict[str, list[int]] = OrderedDict()
    for i, name in enumerate(state_names):
        groups.setdefault(name.rsplit("_", 1)[0], []).append(i)
    return groups


def load_vins_and_demos(policy_path: Path, dataset_root: Path):
    """The vins policy of a checkpoint and a dataset's transitions in its normalised units."""
    policy, pre, _ = load_policy(policy_path)
    if policy.name != "vins":
        raise ValueError(f"diagnostics need a vins policy (V, M and the BC prior); {policy_path} is '{policy.name}'")
    c = policy.config
    demos = DatasetTransitions(require_complete_dataset(dataset_root), c.state_keys, c.goal_key, pre, c.gamma, c.reward)
    return policy, demos


@torch.no_grad()
def ranking_on_dataset(policy_path: Path, dataset_root: Path) -> tuple[float, int]:
    """`VinsPolicy.expert_ranking` of a checkpoint on every frame of a held-out expert dataset, and the frame count."""
    policy, demos = load_vins_and_demos(policy_path, dataset_root)
    return policy.expert_ranking(demos.state, demos.goal, demos.action), len(demos.state)


def group_rmse(err: torch.Tensor, state_names: list[str], stds: torch.Tensor | None = None) -> dict[str, dict]:
    """RMSE of M's one-step error per dim group, normalised (and in raw units where `stds` are given)."""
    out = {}
    for name, idx in dim_groups(state_names).items():
        out[name] = {"rmse_normalised": float(err[:, idx].pow(2).mean().sqrt())}
        if stds is not None:
            out[name]["rmse_raw"] = float((err[:, idx] * stds[idx]).pow(2).mean().sqrt())
    return out


def value_gap(policy, m_sa: torch.Tensor, s_next: torch.Tensor, g: torch.Tensor) -> float:
    """Mean |V(M(s, a)) - V(s')| of M's predictions `m_sa`: how far the score the search gives them is from the real
    next state's."""
    return float((policy.value(m_sa, g) - policy.value(s_next, g)).abs().mean())


def load_transitions(path: Path, policy, last: int) -> dict[str, torch.Tensor]:
    """The last `last` transitions of a VINS+RL replay buffer (safetensors: tensors only, no code), checked against
    the policy's dims."""
    from safetensors.torch import load_file

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"--transitions {path} is not a file; pass a VINS+RL run's"
                         " checkpoints/<step>/training_state/replay_buffer.safetensors")
    try:
        buffer = load_file(str(path))
    except Exception as e:  # noqa: BLE001  any unreadable file is bad input
        raise ValueError(f"--transitions {path} cannot be read as a replay buffer ({type(e).__name__}: {e})") from None
    c = policy.config
    dims = {"s": c.state_dim, "s_next": c.state_dim, "a": c.action_dim, "g": c.goal_dim}
    if any(k not in buffer or buffer[k].ndim != 2 or buffer[k].shape[1] != d for k, d in dims.items()):
        raise ValueError(f"--transitions {path} is not a replay buffer of this policy's states (s, a, s_next, g of"
                         f" {c.state_dim}, {c.action_dim}, {c.state_dim}, {c.goal_dim} values)")
    return {k: buffer[k][-last:].float() for k in dims}


@torch.no_grad()
def diagnose(policy_path: Path, dataset_root: Path, seed: int = 0, transitions: Path | None = None,
             transitions_last: int = 10_000) -> dict:
    """The report; with `transitions` (a VINS+RL replay buffer), M's error and V's gap on its last frames too: the
    agent's own states, where the search acts."""
    policy, demos = load_vins_and_demos(policy_path, dataset_root)
    c = policy.config
    root = Path(dataset_root)
    meta = LeRobotDatasetMetadata(f"local/{root.name}", root=root)
    s, g = demos.state, demos.goal
    s_next, real_next = s[demos.next_row], demos.real_next
    a_expert = demos.action
    a_exec = demos.executed_action if demos.executed_action is not None else a_expert
    torch.manual_seed(seed)

    v = policy.value(s, g)
    mc = demos.mc_return
    bounds = value_report(policy, s, g, mc)
    s_tilde, dist = policy.perturb(s)
    ns_target = policy.value_target(s, g) - c.ns_lambda * dist
    v_tilde = policy.value(s_tilde, g)

    pred = policy.model(s, a_exec)
    err = (pred - s_next)[real_next]
    stds = torch.cat([torch.as_tensor(meta.stats[k]["std"], dtype=torch.float32).reshape(-1) for k in c.state_keys])
    groups = group_rmse(err, c.state_names, stds.clamp(min=c.min_std))
    agent = None
    if transitions is not None:
        t = load_transitions(transitions, policy, transitions_last)
        m_sa = policy.model(t["s"], t["a"])
        agent = {"path": str(transitions), "frames": len(t["s"]),
                 "model_one_step_error": group_rmse(m_sa - t["s_next"], c.state_names),
                 "value_gap": value_gap(policy, m_sa, t["s_next"], t["g"])}

    a_bc = policy.bc(s, g)
    policy.reset()
    chosen = torch.cat([policy.search_actions(s[i:i + 512], g[i:i + 512]) for i in range(0, len(s), 512)])
    return {
        "dataset": str(dataset_root),
        "frames": len(s),
        "value_vs_mc_return": {"mae": float((v - mc).abs().mean()), "bias": float((v - mc).mean()),
                               "mean_v": float(v.mean()), "mean_mc_return": float(mc.mean()),
                               "min_v": bounds.min_v, "max_v": bounds.max_v, "q01_v": bounds.q01, "q99_v": bounds.q99,
                               "v_min": bounds.v_min, "v_max": bounds.v_max,
                               "out_of_bounds": bounds.out_of_bounds()},
        "value_on_perturbed_vs_ns_target": {"mae": float((v_tilde - ns_target).abs().mean()),
                                            "bias": float((v_tilde - ns_target).mean()),
                                            "mean_drop": float((v - v_tilde).mean()),
                                            "mean_lambda_distance": float((c.ns_lambda * dist).mean())},
        "model_one_step_error": groups,
        "value_gap": value_gap(policy, pred[real_next], s_next[real_next], g[real_next]),
        "agent_transitions": agent,
        "ranking_accuracy": policy.expert_ranking(s, g, a_expert, a_bc),
        "action_distance_to_expert": {"vins": float((chosen - a_expert).norm(dim=-1).mean()),
                                      "bc": float((a_bc - a_expert).norm(dim=-1).mean())},
        "terminal_frames": int(demos.done.sum()),
        "search": {"mode": c.search, "searches": c.searches, "reason": c.search_reason},
    }


def format_report(r: dict) -> str:
    v, ns, act = r["value_vs_mc_return"], r["value_on_perturbed_vs_ns_target"], r["action_distance_to_expert"]
    acts_by = "the search" if r["search"]["searches"] else "BC's action"
    lines = [
        f"held-out expert transitions: {r['frames']} frames of {r['dataset']}",
        f"V vs Monte-Carlo return: MAE {v['mae']:.2f} steps, bias {v['bias']:+.2f} (mean V {v['mean_v']:.2f},"
        f" mean return {v['mean_mc_return']:.2f})",
        f"V's range: [{v['min_v']:.2f}, {v['max_v']:.2f}] (1st-99th percentiles [{v['q01_v']:.2f}, {v['q99_v']:.2f}]);"
        f" every return lies in [{v['v_min']:g}, {v['v_max']:g}]",
        *([f"WARNING: {v['out_of_bounds']}"] if v["out_of_bounds"] else []),
        f"V on perturbed states vs the NS target: MAE {ns['mae']:.2f}, bias {ns['bias']:+.2f};"
        f" V drops {ns['mean_drop']:.2f} for lambda*distance {ns['mean_lambda_distance']:.2f}",
        "model one-step RMSE per dim group (normalised / raw units):",
        *[f"  {k:16s} {e['rmse_normalised']:.3f} / {e['rmse_raw']:.5f}" for k, e in r["model_one_step_error"].items()],
        f"|V(M(s, a)) - V(s')|, the search's score of M's prediction against the real next state's: {r['value_gap']:.3f}",
        *agent_lines(r.get("agent_transitions")),
        f"ranking accuracy P[V(M(s, a_expert)) > V(M(s, a_BC))]: {r['ranking_accuracy']:.3f}",
        f"mean distance to the expert's action: the search {act['vins']:.4f}, BC {act['bc']:.4f}",
        f"the checkpoint acts by {acts_by} (search={r['search']['mode']}): {r['search']['reason'] or 'no choice recorded'}",
    ]
    return "\n".join(lines)


def agent_lines(agent: dict | None) -> list[str]:
    if agent is None:
        return []
    return [f"on the agent's own transitions, the last {agent['frames']} of {agent['path']}:",
            "  model one-step RMSE per dim group (normalised): " + ", ".join(
                f"{k} {e['rmse_normalised']:.3f}" for k, e in agent["model_one_step_error"].items()),
            f"  |V(M(s, a)) - V(s')|: {agent['value_gap']:.3f}"]
