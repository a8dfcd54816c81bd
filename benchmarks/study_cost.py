"""What one training for three table rows would save the standard profile: BC, VINS and VINS w/o NS trained
apart (as the study does) against one joint update (BC's row from VINS's own prior, a second value function
without negative sampling on the same minibatches), measured side by side, and the standard profile's
projected wall time on 2 workers with and without it, from the finished jobs' own timings.

    python benchmarks/study_cost.py [--dataset results/datasets/fetch_push_100_clean] [--steps 200] [--rounds 5]
                                    [--results results]

The update rates are interleaved in chunks of --steps (best chunk kept per row), so machine load hits every
row alike. The projection takes each finished table job's `seconds` (results/raw, measured with 2 workers on
the machine's 2 cores) and replaces the three trainings of a setting and seed by VINS's training times the
measured joint/VINS cost ratio; validation and evaluation stay as they are (one training still validates and
evaluates every row). Target: the tables' 5 seeds in under 4 hours on 2 cores.
"""

import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import torch

os.environ.setdefault("HF_HUB_OFFLINE", "1")
torch.set_num_threads(1)

from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402
from lerobot.policies.factory import make_policy, make_pre_post_processors  # noqa: E402

from vins_lerobot.cli import ArgumentParser  # noqa: E402
from vins_lerobot.policies.bc.configuration_bc import BcConfig  # noqa: E402
from vins_lerobot.policies.vins.configuration_vins import VinsConfig  # noqa: E402
from vins_lerobot.study.settings import STANDARD  # noqa: E402
from vins_lerobot.training.in_memory import load_training_tensors, normalised_tensors  # noqa: E402

TARGET_HOURS = 4.0
WORKERS = 2


class Row:
    """One training stream: its policies' losses on a minibatch of its data, one Adam over their parameters."""

    def __init__(self, ds, config, extra_value=None):
        torch.manual_seed(0)
        self.policy = make_policy(config, ds_meta=ds.meta)
        pre, _ = make_pre_post_processors(config, dataset_stats=ds.meta.stats)
        self.data = normalised_tensors(load_training_tensors(ds, config), pre)
        self.n = len(self.data["action"])
        self.extra = extra_value  # a VINS w/o NS policy whose value function trains beside VINS's
        groups = list(self.policy.get_optim_params())
        if extra_value is not None:
            groups.append({"params": list(extra_value.value.parameters()), "lr": extra_value.config.value_lr})
        self.optimizer = torch.optim.Adam(groups, lr=config.lr)
        self.seconds, self.steps = [], 0

    def step(self) -> None:
        batch = {k: v[torch.randint(self.n, (256,))] for k, v in self.data.items()}
        loss, _ = self.policy.forward(batch)
        if self.extra is not None:
            loss = loss + self.extra.value_losses(self.policy.transitions(batch))[0]
        loss.backward()
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        for policy in (self.policy, self.extra):
            if hasattr(policy, "update"):
                policy.update()

    def run(self, steps: int) -> None:
        start = time.perf_counter()
        for _ in range(steps):
            self.step()
        self.seconds.append((time.perf_counter() - start) / steps)

    @property
    def step_seconds(self) -> float:
        return min(self.seconds)


def table_job_seconds(results: Path) -> dict:
    """(dataset, seed) -> variant -> the finished table job's seconds by part."""
    out = defaultdict(dict)
    for path in sorted((results / "raw").glob("*/*/seed*.json")):
        job = json.loads(path.read_text())
        spec = job["job"]
        if spec.get("part", "tables") == "tables" and spec["variant"] in ("bc", "vins", "vins_no_ns"):
            out[(path.parent.parent.name, spec["seed"])][spec["variant"]] = job["seconds"]
    return out


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--dataset", type=Path, default=Path("results/datasets/fetch_push_100_clean"))
    p.add_argument("--steps", type=int, default=200, help="updates per timed chunk")
    p.add_argument("--rounds", type=int, default=5, help="interleaved chunks per row; the fastest is kept")
    p.add_argument("--results", type=Path, default=Path("results"), help="the study's output folder (raw/ timings)")
    a = p.parse_args()
    if not (a.dataset / "meta/info.json").exists():
        sys.exit(f"error: no dataset at {a.dataset}; run `python pipelines/reproduce.py` (or make_demos.py) first")
    if a.steps < 1 or a.rounds < 1:
        sys.exit("error: --steps and --rounds must be >= 1")
    jobs = table_job_seconds(a.results)
    if not jobs:
        sys.exit(f"error: no finished table jobs under {a.results}/raw; run `python pipelines/reproduce.py` first")

    ds = LeRobotDataset(f"local/{a.dataset.name}", root=a.dataset)
    rows = {"BC": Row(ds, BcConfig()), "VINS": Row(ds, VinsConfig()),
            "VINS w/o NS": Row(ds, VinsConfig(negative_sampling=False))}
    no_ns = make_policy(VinsConfig(negative_sampling=False), ds_meta=ds.meta)
    rows["joint: VINS + a V w/o NS"] = Row(ds, VinsConfig(), extra_value=no_ns)
    for _ in range(a.rounds):
        for row in rows.values():
            row.run(a.steps)
    ms = {name: 1000 * row.step_seconds for name, row in rows.items()}
    apart = ms["BC"] + ms["VINS"] + ms["VINS w/o NS"]
    joint = ms["joint: VINS + a V w/o NS"]
    print(f"updates on {a.dataset.name}, batch 256, one thread (best of {a.rounds} x {a.steps}):")
    for name, t in ms.items():
        print(f"  {name:26s} {t:6.2f} ms a step  ({1000 / t:5.0f} steps/s)")
    print(f"  three trainings apart / one joint = {apart / joint:.2f}; joint / VINS alone = {joint / ms['VINS']:.2f}")

    # Per dataset, the mean over its finished seeds of each part, times the profile's seeds.
    per_dataset = defaultdict(lambda: defaultdict(list))
    for (dataset, _), variants in jobs.items():
        seconds = defaultdict(float)
        for variant, parts in variants.items():
            for part, s in parts.items():
                seconds["training" if part == "training" else part] += s
        # Without a w/o NS row (Reach) the joint training is VINS's own: BC's row is its prior.
        ratio = joint / ms["VINS"] if "vins_no_ns" in variants else 1.0
        seconds["joint training"] = variants.get("vins", {}).get("training", 0.0) * ratio
        for part, s in seconds.items():
            per_dataset[dataset][part].append(s)
    seeds = STANDARD.seeds
    total = defaultdict(float)
    for parts in per_dataset.values():
        for part, values in parts.items():
            total[part] += seeds * sum(values) / len(values) / 3600
    shared = total["validation and checkpoints"] + total["evaluation"]
    print(f"the standard profile's tables ({len(per_dataset)} settings x {seeds} seeds, from {len(jobs)} finished"
          f" settings x seeds), core-hours; hours on {WORKERS} workers:")
    print(f"  validation and checkpoints {total['validation and checkpoints']:5.1f}, evaluation {total['evaluation']:5.1f}"
          f" (the same either way); training apart {total['training']:5.1f}, joint {total['joint training']:5.1f}")
    for name, train in (("three trainings apart", total["training"]), ("joint training", total["joint training"]),
                        ("no training at all", 0.0)):
        print(f"  {name:22s} {shared + train:5.1f} core-hours, {(shared + train) / WORKERS:4.1f} h"
              f"  (target {TARGET_HOURS:g} h)")
    print(f"  the perturbation sweep beside them: {total['perturbation']:.1f} core-hours")

if __name__ == "__main__":
    main()
