"""select_action latency of vins at the default k, one observation, side by side in one run.

    python benchmarks/select_action.py [--dataset datasets/fetch_push_200] [--calls 500]

Rows: torch's default thread count while another process keeps a core busy (the case of stock lerobot-eval and
robot loops on a loaded machine), the policy as shipped (it runs on one thread and restores the caller's
setting) and without that guard; and one thread set by the caller. Target: the shipped policy at default
threads on a loaded machine <= 2 ms a call, as with one thread.
"""

import multiprocessing as mp
import sys
import time
from pathlib import Path

import torch

from vins_lerobot.cli import ArgumentParser


def spin(stop) -> None:
    while not stop.is_set():
        sum(range(10_000))


def latency_ms(select, batch, calls: int) -> float:
    for _ in range(50):
        select(batch)
    start = time.perf_counter()
    for _ in range(calls):
        select(batch)
    return 1000 * (time.perf_counter() - start) / calls


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--dataset", type=Path, default=Path("datasets/fetch_push_200"))
    p.add_argument("--calls", type=int, default=500)
    a = p.parse_args()
    if not (a.dataset / "meta/info.json").exists():
        sys.exit(f"error: no dataset at {a.dataset}; run `make demo` (or pipelines/make_demos.py) first")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    import vins_lerobot.policies  # noqa: F401
    from vins_lerobot.data.features import observation_batch
    from vins_lerobot.envs.fetch import get_task, make_env
    from vins_lerobot.policies.vins.configuration_vins import VinsConfig
    from vins_lerobot.policies.vins.modeling_vins import VinsPolicy

    default_threads = torch.get_num_threads()
    cfg = VinsConfig()
    ds = LeRobotDataset(f"local/{a.dataset.name}", root=a.dataset)
    policy = make_policy(cfg, ds_meta=ds.meta).eval()
    pre, _ = make_pre_post_processors(cfg, dataset_stats=ds.meta.stats)
    batch = pre(observation_batch(get_task("push"), [make_env("push").reset(seed=1)[0]]))
    unguarded = VinsPolicy.select_action.__wrapped__.__get__(policy)

    stop = mp.Event()
    busy = mp.Process(target=spin, args=(stop,), daemon=True)
    busy.start()
    try:
        shipped = latency_ms(policy.select_action, batch, a.calls)
        assert torch.get_num_threads() == default_threads  # the caller's setting is left as it was
        raw = latency_ms(unguarded, batch, a.calls)
        torch.set_num_threads(1)
        one = latency_ms(policy.select_action, batch, a.calls)
    finally:
        stop.set()
        busy.join()
    print(f"vins select_action, k = {cfg.n_candidates}, one observation, another process busy on one core:")
    print(f"  as shipped, torch's default {default_threads} threads  {shipped:6.2f} ms a call  (target <= 2 ms)")
    print(f"  without the one-thread guard                  {raw:6.2f} ms a call  ({raw / shipped:.1f}x the shipped)")
    print(f"  one thread set by the caller                  {one:6.2f} ms a call  (shipped / one = {shipped / one:.2f})")


if __name__ == "__main__":
    main()
