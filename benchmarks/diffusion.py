"""The study's Diffusion Policy peer on one core: training steps/s beside VINS's, the wall time of one training
by the standard profile, select_action latency and the process's peak memory, measured side by side in one run.

    python benchmarks/diffusion.py [--dataset datasets/fetch_push_200] [--steps 300] [--calls 400]

Targets: select_action (one observation, the replanning calls included) within the 40 ms of 25 Hz control;
peak memory per process under 4 GB. The training wall time is projected from the measured rates: the profile's
steps at the measured steps/s plus its validation points at the measured episodes/s.
"""

import resource
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch

from vins_lerobot.cli import ArgumentParser


def train_rate(policy_type: str, fields: dict, data: Path, out: Path, steps: int, batch_size: int):
    from vins_lerobot.study.jobs import train_policy
    from vins_lerobot.study.settings import STANDARD

    profile = replace(STANDARD, steps=steps, eval_freq=0, batch_size=batch_size)
    result = train_policy(data, out, policy_type, fields, profile, seed=0)
    return result, steps / result.seconds


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--dataset", type=Path, default=Path("datasets/fetch_push_200"))
    p.add_argument("--steps", type=int, default=300, help="training steps timed per policy")
    p.add_argument("--calls", type=int, default=400, help="select_action calls timed")
    p.add_argument("--episodes", type=int, default=20, help="validation episodes timed")
    a = p.parse_args()
    if not (a.dataset / "meta/info.json").exists():
        sys.exit(f"error: no dataset at {a.dataset}; run `make demo` (or pipelines/make_demos.py) first")
    if min(a.steps, a.calls, a.episodes) < 1:
        sys.exit("error: --steps, --calls and --episodes must be >= 1")
    from vins_lerobot.data.features import observation_batch
    from vins_lerobot.envs.fetch import get_task, make_env
    from vins_lerobot.eval.rollout import PolicyActor, run_episodes
    from vins_lerobot.study.settings import DIFFUSION_FIELDS, PEER_BATCH_SIZES, STANDARD

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        diffusion, diffusion_rate = train_rate("diffusion", DIFFUSION_FIELDS, a.dataset, Path(tmp) / "diffusion",
                                               a.steps, PEER_BATCH_SIZES["diffusion"])
        _, vins_rate = train_rate("vins", {}, a.dataset, Path(tmp) / "vins", a.steps, STANDARD.batch_size)
    policy, pre, post = diffusion.policy.eval(), diffusion.preprocessor, diffusion.postprocessor
    task = get_task("push")
    env = make_env(task)
    observation = env.reset(seed=1)[0]
    latencies = []
    policy.reset()
    with torch.no_grad():
        for i in range(a.calls):
            start = time.perf_counter()
            action = post(policy.select_action(pre(observation_batch(task, [observation]))))
            latencies.append(1000 * (time.perf_counter() - start))
            observation, *_ = env.step(action[0].numpy())
            if i % 50 == 49:
                observation = env.reset(seed=i)[0]
                policy.reset()
    env.close()
    start = time.perf_counter()
    seeds = list(range(10_000, 10_000 + a.episodes))
    for i in range(0, len(seeds), 10):
        run_episodes(PolicyActor(policy, pre, post), task, seeds[i:i + 10])
    episodes_per_s = a.episodes / (time.perf_counter() - start)
    points = STANDARD.steps // STANDARD.eval_freq
    projected = STANDARD.steps / diffusion_rate + points * STANDARD.eval_episodes / episodes_per_s
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    latencies.sort()
    params = sum(x.numel() for x in policy.parameters())
    print(f"Diffusion Policy peer ({params / 1e6:.2f}M parameters, DDIM {DIFFUSION_FIELDS['num_inference_steps']}"
          f" steps), one core, {a.dataset.name}:")
    print(f"  training, batch {PEER_BATCH_SIZES['diffusion']}    {diffusion_rate:7.1f} steps/s  (VINS, batch"
          f" {STANDARD.batch_size}: {vins_rate:.1f} steps/s; VINS / Diffusion = {vins_rate / diffusion_rate:.1f})")
    print(f"  one training, standard profile  {projected / 60:7.1f} min  ({STANDARD.steps} steps + {points} x"
          f" {STANDARD.eval_episodes} validation episodes at {episodes_per_s:.1f} episodes/s)")
    print(f"  select_action, one observation  {sum(latencies) / len(latencies):7.2f} ms a call on average,"
          f" {latencies[-1]:.1f} ms the slowest (a replan; target <= 40 ms)")
    print(f"  peak memory of this process     {peak_gb:7.2f} GB  (target < 4 GB)")


if __name__ == "__main__":
    main()
