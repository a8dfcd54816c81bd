"""Which part of VINS+RL's update makes its first stages lose success on Push? (results/rl_variants.md)

    .venv/bin/python scripts/rl_first_stages.py VARIANT SEED [ENV_STEPS]   # prints one JSON line

Runs train_rl from the quick study's offline vins checkpoint of SEED (results/runs/push_100_clean/vins/seedN)
for ENV_STEPS (default 5,000), evaluating on 100 episodes every 10,000 env steps and at the end. Variants start from E (the search around BC,
gamma 0.98, bootstrap past the time limit, mu = 1 x L_ns on demonstrations anchored to their return) and
change one thing: which optimizer group learns, the step size, V's data, the discount, or the NS anchor.
"""

import json
import sys
from pathlib import Path

import torch

import vins_lerobot.rl.vins_rl as vins_rl
from vins_lerobot.policies.vins import losses

ROOT = Path(__file__).resolve().parents[1]
E = {"around_bc": True, "ns_mu": 1.0, "ns_anchor": "mc_return", "gamma": 0.98, "bootstrap_time_limit": True}
LR_SCALE = {"freeze_V": (0.0, 1.0), "freeze_M": (1.0, 0.0), "lr0.1": (0.1, 0.1)}  # (V, M) learning-rate factors
OPTIONS = {"E": {}, **{k: {} for k in LR_SCALE}, "Vdemo": {},
           "g1": {"gamma": None, "bootstrap_time_limit": False},  # the checkpoint's gamma 1, time limit terminal
           "F": {"ns_anchor": "target", "clip_targets": True}}  # the study's VINS+RL


def optimizer_scaled(scale_v: float, scale_m: float):
    def make(policy, train_bc=False):
        c = policy.config
        return torch.optim.Adam([{"params": list(policy.value.parameters()), "lr": c.value_lr * scale_v},
                                 {"params": list(policy.model.parameters()), "lr": c.model_lr * scale_m}])
    return make


def update_v_on_demos_only(policy, optimizer, batch, demo_batch=None, ns_mu=0.0, v_min=None):
    """V's TD and L_ns on the demonstration minibatch only; M still learns from the whole buffer."""
    d = demo_batch
    _, l_td = policy.td_loss(d["s"], d["g"], d["r"], d["s_next"], d["terminal"], v_min)
    l_ns = policy.ns_loss(d["s"], d["g"], anchor=d.get("g_mc"), v_min=v_min)
    l_model = policy.model_loss(batch["s"], batch["a"], batch["s_next"])
    optimizer.zero_grad(set_to_none=True)
    (losses.value_loss(l_td, l_ns, ns_mu) + l_model).backward()
    optimizer.step()
    policy.update()
    return {}


def main(variant: str, seed: int, env_steps: int = 5000) -> dict:
    if variant in LR_SCALE:
        vins_rl.make_optimizer = optimizer_scaled(*LR_SCALE[variant])
    if variant == "Vdemo":
        vins_rl.update = update_v_on_demos_only
    checkpoint = ROOT / f"results/runs/push_100_clean/vins/seed{seed}/checkpoints/last/pretrained_model"
    cfg = vins_rl.RLConfig(**{**E, **OPTIONS[variant]}, policy_path=checkpoint, task="push", env_steps=env_steps,
                           eval_freq=min(env_steps, 10_000), eval_episodes=100, seed=seed,
                           dataset_root=ROOT / "results/datasets/fetch_push_100_clean",
                           output_dir=ROOT / f"outputs/rl_first_stages/{variant}_seed{seed}_{env_steps}")
    result = vins_rl.train_rl(cfg, progress=False, log=lambda *_: None)
    return {"variant": variant, "seed": seed, "curve": [(c["env_steps"], c["success_rate"]) for c in result["curve"]]}


if __name__ == "__main__":
    if len(sys.argv) not in (3, 4) or sys.argv[1] not in OPTIONS:
        sys.exit(f"usage: rl_first_stages.py {{{','.join(OPTIONS)}}} SEED [ENV_STEPS]")
    print(json.dumps(main(sys.argv[1], int(sys.argv[2]), *map(int, sys.argv[3:]))), flush=True)
