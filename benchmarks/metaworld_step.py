"""The cost of acting on Meta-World against the simulator's own step, side by side in one run.

    python benchmarks/metaworld_step.py [--task push-v3] [--steps 200] [--rounds 7]

Rows: one env step of the task (MuJoCo, 5 substeps), and one select_action of bc and of vins at its default
search on Meta-World (the preset's k = 50 candidates through M and V) and at each `--k`, on one observation and
on a batch of 10 (the evaluator's lockstep envs), per observation. The rows are timed in interleaved rounds, so a change in machine load hits every row
alike; each row's ratio to the env step is taken within a round, and the median round and the range are
printed. The networks are freshly initialised on a small dataset of the task: their cost does not depend on
the weights. Target: vins per observation <= the env step, in the evaluator's batch.
"""

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from vins_lerobot.cli import ArgumentParser


def per_call_ms(fn, calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return 1000 * (time.perf_counter() - start) / calls


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--task", default="push-v3")
    p.add_argument("--steps", type=int, default=200, help="env steps timed per round (select_action: half as many)")
    p.add_argument("--rounds", type=int, default=7, help="interleaved rounds; the median and range are printed")
    p.add_argument("--k", type=int, nargs="*", default=[200], help="vins rows at other numbers of candidates (the"
                   " paper's 200 by default)")
    a = p.parse_args()
    if a.steps < 2 or a.rounds < 1 or any(k < 1 for k in a.k):
        p.error(f"--steps must be >= 2, --rounds and every --k >= 1, got {a.steps}, {a.rounds} and {a.k}")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    import vins_lerobot.policies  # noqa: F401
    from vins_lerobot.data.demos import DemoConfig, make_demos
    from vins_lerobot.data.features import observation_batch
    from vins_lerobot.envs.tasks import get_task, make_env
    from vins_lerobot.policies.bc.configuration_bc import BcConfig
    from vins_lerobot.policies.presets import METAWORLD_N_CANDIDATES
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

    rows = {"env step": (env_step, a.steps, 1)}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "demos"
        make_demos(DemoConfig(task=task.env_id, n=1, out=root), progress=False)
        meta = LeRobotDataset(f"local/{root.name}", root=root).meta
        configs = [("bc", BcConfig()), ("vins", VinsConfig())]
        configs += [(f"vins k={k}", VinsConfig(n_candidates=k)) for k in a.k if k != METAWORLD_N_CANDIDATES]
        for name, cfg in configs:
            policy = make_policy(cfg, ds_meta=meta).eval()
            name = f"vins k={cfg.n_candidates}" if name == "vins" else name  # the preset's, now resolved
            pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
            for n in (1, 10):
                batch = pre(observation_batch(task, [obs] * n))
                rows[f"{name} select_action, batch of {n}, per observation"] = (
                    lambda p=policy, b=batch: (p.reset(), p.select_action(b)), a.steps // 2, n)
        with torch.no_grad():
            for fn, calls, _ in rows.values():  # warm-up
                per_call_ms(fn, 10)
            ms = {label: [] for label in rows}
            for _ in range(a.rounds):
                for label, (fn, calls, n) in rows.items():
                    ms[label].append(per_call_ms(fn, calls) / n)
    env_ms = np.array(ms["env step"])
    print(f"metaworld/{a.task}, one torch thread, {a.rounds} interleaved rounds (median [min, max] of the rounds):")
    for label, values in ms.items():
        v, ratio = np.array(values), np.array(values) / env_ms
        print(f"  {label:56s} {np.median(v):7.3f} ms   {np.median(ratio):5.2f}x the env step"
              f" [{ratio.min():.2f}, {ratio.max():.2f}]")


if __name__ == "__main__":
    main()
