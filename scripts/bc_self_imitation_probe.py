"""Would the BC prior gain from the agent's own successes? A one-shot check on a finished VINS+RL run
(results/rl_variants.md): fine-tune pi_BC of one of its checkpoints on the demonstrations plus the collected
episodes of its replay buffer (those that end at the goal, or all of them), save the result as a new
pretrained_model, then evaluate it with pipelines/evaluate.py.

    .venv/bin/python scripts/bc_self_imitation_probe.py RUN_DIR CHECKPOINT OUT [--which held|all] [--steps 5000] [--lr 3e-4]
"""

import argparse
import json
import shutil
from pathlib import Path

import torch
from lerobot.datasets.utils import load_info
from safetensors.torch import load_file

from vins_lerobot.eval.evaluate import checkpoint_dataset_root
from vins_lerobot.eval.rollout import load_policy
from vins_lerobot.policies.vins import losses
from vins_lerobot.rl.vins_rl import BUFFER_FILE, EPISODE_STEPS, OPTIONS_FILE


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", type=Path)
    p.add_argument("checkpoint", help="e.g. 0100000")
    p.add_argument("out", type=Path)
    p.add_argument("--which", choices=("held", "all"), default="held", help="the episodes that end at the goal, or all")
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--lr", type=float, default=3e-4)
    a = p.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    state = a.run_dir / "checkpoints/last/training_state"
    src = a.run_dir / "checkpoints" / a.checkpoint / "pretrained_model"
    buffer = load_file(str(state / BUFFER_FILE))
    n_envs = json.loads((state / OPTIONS_FILE).read_text())["n_envs"]
    n_demo = load_info(checkpoint_dataset_root(src))["total_frames"]  # the buffer starts with the demonstrations
    n = len(buffer["s"]) - n_demo
    # collect() appends each batch of n_envs episodes time-major: (batch, t, env) -> (episode, t)
    episodes = (n_demo + torch.arange(n)).reshape(-1, EPISODE_STEPS, n_envs).permute(0, 2, 1).reshape(-1, EPISODE_STEPS)
    r = buffer["r"][episodes]
    held = r[:, -1] == 0
    print(f"{len(episodes)} collected episodes: goal reached at any step {(r == 0).any(1).float().mean():.1%},"
          f" held at the last step {held.float().mean():.1%}")
    chosen = episodes[held] if a.which == "held" else episodes
    idx = torch.cat([torch.arange(n_demo), chosen.reshape(-1)])
    s, g, act = buffer["s"][idx], buffer["g"][idx], buffer["a"][idx]
    policy, _, _ = load_policy(src)
    optimizer = torch.optim.Adam(policy.bc.parameters(), lr=a.lr)
    for step in range(a.steps):
        j = torch.randint(len(idx), (256,))
        loss = losses.bc_loss(policy.bc(s[j], g[j]), act[j])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if step % 1000 == 0:
            print(f"step {step}: L_bc {loss.item():.4f}")
    shutil.rmtree(a.out, ignore_errors=True)
    shutil.copytree(src, a.out)  # the processors and train_config.json; the weights are replaced below
    policy.save_pretrained(a.out)
    print(f"saved {a.out}; evaluate: python pipelines/evaluate.py --policy.path={a.out} --env push --validation")


if __name__ == "__main__":
    main()
