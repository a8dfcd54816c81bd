"""The cost of acting on Meta-World against the simulator's own step, side by side in one run.

    python benchmarks/metaworld_step.py [--task push-v3] [--steps 500]

Rows: one env step of the task (MuJoCo, 5 substeps), and one select_action of bc and of vins at its default
search (k candidates through M and V) on one observation and on a batch of 10 (the evaluator's lockstep
envs), per observation. The networks are freshly initialised on a small dataset of the task: their cost does
not depend on the weights. Target: vins per observation <= the env step, in the evaluator's batch.
"""

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from vins_lerobot.cli import ArgumentParser


def per_call_ms(fn, calls: int) -> float:
    for _ in range(20):
        fn()
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return 1000 * (time.perf_counter() - start) / calls


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--task", default="push-v3")
    p.add_argument("--steps", type=int, default=500, help="calls timed per row")
    a = p.parse_args()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    import vins_lerobot.policies  # noqa: F401
    from vins_lerobot.data.demos import DemoConfig, make_demos
    from vins_lerobot.envs.tasks import get_task, make_env
    from vins_lerobot.eval.rollout import observation_batch
    from vins_lerobot.policies.bc.configuration_bc import BcConfig
    from vins_lerobot.policies.vins.configuration_vins import VinsConfig

    torch.set_num_threads(1)
    task = get_task(f"metaworld/{a.task}")
    env = make_env(task)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)

    def env_step():
        env.step(rng.uniform(-1, 1, 4))
        if env.env.curr_path_length >= 499:
            env.reset(seed=int(rng.integers(1 << 30)))

    rows = {"env step": per_call_ms(env_step, a.steps)}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "demos"
        make_demos(DemoConfig(task=task.env_id, n=1, out=root), progress=False)
        meta = LeRobotDataset(f"local/{root.name}", root=root).meta
        for name, cfg in (("bc", BcConfig()), ("vins", VinsConfig())):
            policy = make_policy(cfg, ds_meta=meta).eval()
            pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
            for n in (1, 10):
                batch = pre(observation_batch(task, [obs] * n))
                with torch.no_grad():
                    rows[f"{name} select_action, batch of {n}, per observation"] = per_call_ms(
                        lambda p=policy, b=batch: (p.reset(), p.select_action(b)), a.steps // 2) / n
    env_ms = rows["env step"]
    print(f"metaworld/{a.task}, one torch thread:")
    for label, ms in rows.items():
        print(f"  {label:50s} {ms:7.3f} ms  ({ms / env_ms:.2f}x the env step)")


if __name__ == "__main__":
    main()
