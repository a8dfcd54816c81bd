"""V through M's ranking accuracy on held-out expert frames, with and without negatives at the search's scale
(`--policy.action_ns_margin`), trained side by side on the Meta-World study's datasets, and what the extra loss
costs a training step.

    python benchmarks/ranking.py [--tasks push-v3 assembly-v3] [--regime clean] [--seeds 1] [--margin 1.0]

Needs the study's datasets and held-out demonstrations (`reproduce.py metaworld` makes both under
results/metaworld/datasets). Each policy is trained as the study trains its VINS (the Meta-World profile's 5,000
steps, batch 256), with V and M on every episode and no validation; the accuracy is P[V(M(s, a_expert)) >
V(M(s, pi_BC(s)))] on every frame of the task's held-out demonstrations (50: chance).
"""

import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from vins_lerobot.cli import ArgumentParser


def main() -> None:
    from vins_lerobot.study.metaworld import METAWORLD_DEMOS, METAWORLD_TASKS

    p = ArgumentParser(description=__doc__)
    p.add_argument("--work_dir", type=Path, default=Path("results/metaworld"), help="the Meta-World study's folder")
    p.add_argument("--tasks", nargs="+", default=METAWORLD_TASKS)
    p.add_argument("--regime", choices=["clean", "noisy"], default="clean")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--margin", type=float, default=1.0, help="action_ns_margin of the second policy")
    p.add_argument("--steps", type=int, default=None, help="training steps (default: the Meta-World profile's)")
    a = p.parse_args()
    import torch

    from vins_lerobot.eval.diagnose import ranking_on_dataset
    from vins_lerobot.study.jobs import dataset_path, heldout_path, train_policy
    from vins_lerobot.study.metaworld import METAWORLD_PROFILE

    torch.set_num_threads(1)
    profile = replace(METAWORLD_PROFILE, eval_freq=0, steps=a.steps or METAWORLD_PROFILE.steps)
    for task in a.tasks:
        for path in (dataset_path(a.work_dir, f"metaworld/{task}", METAWORLD_DEMOS, a.regime),
                     heldout_path(a.work_dir, f"metaworld/{task}")):
            if not (path / "meta/info.json").is_file():
                sys.exit(f"error: no dataset at {path}; run `python pipelines/reproduce.py metaworld` first")
    variants = {"state NS (the default V)": {}, f"+ action NS, margin {a.margin:g}": {"action_ns_margin": a.margin}}
    rows, seconds = [], {v: [] for v in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for task in a.tasks:
            data = dataset_path(a.work_dir, f"metaworld/{task}", METAWORLD_DEMOS, a.regime)
            held = heldout_path(a.work_dir, f"metaworld/{task}")
            accuracy = {v: [] for v in variants}
            for seed in range(a.seeds):
                for v, fields in variants.items():
                    out = Path(tmp) / f"{task}_{seed}_{len(accuracy[v])}_{len(fields)}"
                    result = train_policy(data, out, "vins", {"search": "on", **fields}, profile, seed)
                    checkpoint = out / "checkpoints" / "last" / "pretrained_model"
                    accuracy[v].append(100 * ranking_on_dataset(checkpoint, held)[0])
                    seconds[v].append(result.seconds / result.steps)
            rows.append((task, {v: float(np.mean(x)) for v, x in accuracy.items()}))
            print(f"{task:26s} " + "  ".join(f"{v}: {x:5.1f}" for v, x in rows[-1][1].items()), flush=True)
    print(f"{'mean over ' + str(len(rows)) + ' tasks':26s} "
          + "  ".join(f"{v}: {np.mean([r[v] for _, r in rows]):5.1f}" for v in variants))
    base, extra = (np.mean(seconds[v]) for v in variants)
    print(f"training step: {1000 * base:.1f} ms without, {1000 * extra:.1f} ms with action NS ({extra / base:.2f}x);"
          f" {a.seeds} seed(s), {a.regime} demonstrations, {profile.steps} steps")


if __name__ == "__main__":
    main()
