"""Training steps/s side by side at one batch size on the same data, and select_action latency.

    python benchmarks/train_throughput.py [--dataset datasets/fetch_push_200] [--steps 600] [--batch 256]

Rows: pipelines/train.py's in-memory loop for vins (its bounded value function: clipped targets and the
regression on the return) and for the paper-literal value function (`clip_targets=false mc_value_weight=0`); a bare
PyTorch loop with the same networks and losses on in-memory tensors. Targets: pipelines/train.py >= 0.8x the bare
loop; bounding V costs <= 5% (bounded / paper-literal >= 0.95); vins select_action <= 2 ms a call at the default k on
one thread. Stock lerobot-train against pipelines/train.py: benchmarks/stock_train.py.
"""

import os
import sys
import tempfile
import time
from pathlib import Path

import torch

os.environ.setdefault("HF_HUB_OFFLINE", "1")
torch.set_num_threads(1)

from lerobot.configs.default import DatasetConfig  # noqa: E402
from lerobot.configs.train import TrainPipelineConfig  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402
from lerobot.policies.factory import make_policy, make_pre_post_processors  # noqa: E402

from vins_lerobot.cli import ArgumentParser  # noqa: E402
from vins_lerobot.data.features import observation_batch  # noqa: E402
from vins_lerobot.envs.fetch import get_task, make_env  # noqa: E402
from vins_lerobot.policies.vins.configuration_vins import DEFAULT_N_CANDIDATES, VinsConfig  # noqa: E402
from vins_lerobot.training.in_memory import load_training_tensors, normalised_tensors, train  # noqa: E402

PAPER_LITERAL = {"ns_anchor": "target", "clip_targets": False, "mc_value_weight": 0.0}


def pipeline_rate(root: Path, steps: int, batch: int, out: Path, **fields) -> float:
    cfg = TrainPipelineConfig(dataset=DatasetConfig(repo_id=f"local/{root.name}", root=str(root)),
                              policy=VinsConfig(**fields), output_dir=out, steps=steps, batch_size=batch,
                              save_freq=steps, num_workers=0, eval_freq=0, seed=0)
    result = train(cfg, progress=False)
    return result.steps / result.seconds


def bare_rate(root: Path, steps: int, batch: int) -> float:
    cfg = VinsConfig()
    ds = LeRobotDataset(f"local/{root.name}", root=root)
    policy = make_policy(cfg, ds_meta=ds.meta)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=ds.meta.stats)
    data = normalised_tensors(load_training_tensors(ds, cfg), pre)
    opt = torch.optim.Adam(policy.get_optim_params())
    n = len(data["action"])
    start = time.perf_counter()
    for _ in range(steps):
        idx = torch.randint(n, (batch,))
        loss, _ = policy.forward({k: v[idx] for k, v in data.items()})
        loss.backward()
        opt.step()
        opt.zero_grad(set_to_none=True)
        policy.update()
    return steps / (time.perf_counter() - start)


def select_action_latency_ms(root: Path, calls: int = 500) -> float:
    cfg = VinsConfig()
    ds = LeRobotDataset(f"local/{root.name}", root=root)
    policy = make_policy(cfg, ds_meta=ds.meta).eval()
    pre, _ = make_pre_post_processors(cfg, dataset_stats=ds.meta.stats)
    env = make_env("push")
    batch = pre(observation_batch(get_task("push"), [env.reset(seed=1)[0]]))
    for _ in range(50):
        policy.select_action(batch)
    start = time.perf_counter()
    for _ in range(calls):
        policy.select_action(batch)
    return 1000 * (time.perf_counter() - start) / calls


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--dataset", type=Path, default=Path("datasets/fetch_push_200"))
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--repeats", type=int, default=2, help="interleaved repeats of the in-memory rows; best kept")
    a = p.parse_args()
    if not (a.dataset / "meta/info.json").exists():
        sys.exit(f"error: no dataset at {a.dataset}; run `make demo` (or pipelines/make_demos.py) first")
    with tempfile.TemporaryDirectory() as tmp:
        pipeline = paper = bare = 0.0
        for r in range(a.repeats):  # interleaved, so machine load hits every row alike
            pipeline = max(pipeline, pipeline_rate(a.dataset, a.steps, a.batch, Path(tmp) / f"pipeline{r}"))
            paper = max(paper, pipeline_rate(a.dataset, a.steps, a.batch, Path(tmp) / f"paper{r}", **PAPER_LITERAL))
            bare = max(bare, bare_rate(a.dataset, a.steps, a.batch))
    latency = select_action_latency_ms(a.dataset)
    print(f"vins training on {a.dataset.name}, batch {a.batch}, one thread:")
    print(f"  pipelines/train.py   {pipeline:8.1f} steps/s")
    print(f"  paper-literal V      {paper:8.1f} steps/s   bounded/paper  = {pipeline / paper:5.2f}  (target >= 0.95)")
    print(f"  bare PyTorch loop    {bare:8.1f} steps/s   pipeline/bare  = {pipeline / bare:5.2f}  (target >= 0.8)")
    print(f"vins select_action at k={DEFAULT_N_CANDIDATES}: {latency:.2f} ms a call (target <= 2 ms)")


if __name__ == "__main__":
    main()
