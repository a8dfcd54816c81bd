"""Learning curves of the study's methods: validation success and V's bias against training steps.

A job is one (dataset, method, training seed): train with a learning curve every `eval_freq` steps
(`pipelines/train.py --eval_freq`), then write `raw/<dataset>/<method>/seed<k>.json` atomically; finished
jobs are skipped on a rerun. `write_curves` turns every raw result into `learning_curves.md` (success at
each step, mean over seeds) and `learning_curves.png`.
"""

from __future__ import annotations

import json
import shutil
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from vins_lerobot.atomic import write_json, write_text
from vins_lerobot.outputs import save_figure
from vins_lerobot.study.jobs import TrainingJob, dataset_path, git_commit, policy_config
from vins_lerobot.study.markdown import markdown_table
from vins_lerobot.study.settings import DIFFUSION_FIELDS, PEER_BATCH_SIZES, REGIMES, TASK_TITLES

CURVE_DATASETS = [("push", 100), ("pick", 100)]
# method -> (policy type, config fields). "vins" is the default; the others say what they change.
CURVE_METHODS = {
    "bc": ("bc", {}),
    "vins": ("vins", {}),
    # the paper's value function, unclipped and without the return regression
    "vins_paper_literal": ("vins", {"clip_targets": False, "ns_anchor": "target", "mc_value_weight": 0.0}),
    "vins_target_anchor_clipped": ("vins", {"ns_anchor": "target", "mc_value_weight": 0.0}),
    "vins_target_anchor_clipped_tau_0.001": ("vins", {"ns_anchor": "target", "mc_value_weight": 0.0, "tau": 0.001}),
    "vins_mc_anchor_clipped": ("vins", {"ns_anchor": "mc_return", "mc_value_weight": 0.0}),
    # the peers' CPU-sized Diffusion Policy at its own batch: does it still climb past the stopping rule's budget?
    "diffusion": ("diffusion", DIFFUSION_FIELDS),
}
DEFAULT_CURVE_METHODS = ["bc", "vins"]


@dataclass(frozen=True)
class CurveJob(TrainingJob):
    task: str
    n_demos: int
    regime: str
    method: str
    seed: int
    root: str
    steps: int = 50_000
    eval_freq: int = 5_000
    episodes: int = 100  # validation episodes per point
    batch_size: int = 256
    extra: dict = field(hash=False, compare=False, default_factory=dict)

    @property
    def trained(self) -> str:
        return self.method


def plan_curves(root: Path, methods: list[str], seeds: int, datasets=CURVE_DATASETS, regimes=tuple(REGIMES),
                **sizes) -> list[CurveJob]:
    """Seed 0 of every (dataset, method) before any seed 1, so a partial run covers every setting."""
    return [CurveJob(task, n, regime, method, seed, str(root),
                     **{"batch_size": PEER_BATCH_SIZES.get(CURVE_METHODS[method][0], 256), **sizes})
            for seed in range(seeds) for task, n in datasets for regime in regimes for method in methods]


def run_curve_job(job: CurveJob) -> dict:

    import torch
    from lerobot.configs.default import DatasetConfig, EvalConfig
    from lerobot.configs.train import TrainPipelineConfig

    from vins_lerobot.eval.learning_curve import dataset_validation, read_curve
    from vins_lerobot.training.in_memory import train

    torch.set_num_threads(1)
    data = dataset_path(Path(job.root), job.task, job.n_demos, job.regime)
    if not (data / "meta" / "info.json").is_file():
        raise FileNotFoundError(f"no LeRobot dataset at {data}; rerun the curves, which make it first")
    policy_type, fields = CURVE_METHODS[job.method]
    run_dir = job.run_dir
    shutil.rmtree(run_dir, ignore_errors=True)  # an interrupted job starts over
    cfg = TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=f"local/{data.name}", root=str(data)),
        policy=policy_config(policy_type, {**fields, **job.extra}), output_dir=run_dir, steps=job.steps,
        batch_size=job.batch_size, save_freq=job.steps, num_workers=0, eval_freq=job.eval_freq,
        eval=EvalConfig(n_episodes=job.episodes, batch_size=min(10, job.episodes)), seed=job.seed,
    )
    trained = train(cfg, progress=False, validation=dataset_validation(data))
    value_fields = ("ns_anchor", "clip_targets", "mc_value_weight", "tau", "ns_lambda", "ns_mu", "negative_sampling")
    resolved = {k: getattr(trained.policy.config, k) for k in value_fields if hasattr(trained.policy.config, k)}
    result = {"job": {k: v for k, v in asdict(job).items() if k != "root"}, "train_seconds": trained.seconds,
              "config": {**fields, **job.extra}, "resolved_config": resolved,  # what the defaults were at the time
              "git_commit": git_commit(),
              "curve": read_curve(run_dir / "learning_curve.csv")}
    write_json(job.result_path, result)
    return result


def load_curve_results(root: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((Path(root) / "raw").glob("*/*/seed*.json"))]


def _title(dataset: str) -> str:
    task, n, regime = dataset.split("_")
    return f"{TASK_TITLES.get(task, task)} {n}, {regime}"


def collect_curves(results: list[dict]) -> dict:
    """(dataset, method) -> {step: {measure: [per-seed values]}}."""
    table: dict = {}
    for r in sorted(results, key=lambda r: r["job"]["seed"]):
        job = r["job"]
        per_step = table.setdefault((f"{job['task']}_{job['n_demos']}_{job['regime']}", job["method"]), {})
        for row in r["curve"]:
            cell = per_step.setdefault(int(row["step"]), {})
            for measure in ("success_rate", "final_success_rate", "value_bias", "value_min"):
                if measure in row:
                    cell.setdefault(measure, []).append(row[measure])
    return table


def _cell(values: list[float] | None, scale: float = 100.0) -> str:
    if not values:
        return ""
    v = scale * np.asarray(values)
    return f"{v.mean():.0f}" if len(v) == 1 else f"{v.mean():.0f} ± {v.std(ddof=1):.0f}"


def write_curves(root: Path, out_dir: Path, header: str) -> tuple[Path, Path]:
    """learning_curves.md (a table per dataset: success and V's bias at each evaluated step) and .png."""

    results = load_curve_results(root)
    table = collect_curves(results)
    datasets = sorted({d for d, _ in table})
    methods = [m for m in CURVE_METHODS if any(m == mm for _, mm in table)]
    configs = {m: CURVE_METHODS[m] for m in methods}
    sizes = sorted({(r["job"]["steps"], r["job"]["eval_freq"], r["job"]["episodes"]) for r in results})
    lines = [header, "",
             "; ".join(f"{steps} training steps, evaluated every {freq} steps on {eps} validation episodes"
                       for steps, freq, eps in sizes) + " (the validation seed stream, never the evaluation one);"
             " V's bias on 20 held-out expert episodes (fresh rollouts of the dataset's expert) per point.", "",
             "Commits the jobs ran at: " + ", ".join(f"{c} ({n} jobs)" for c, n in sorted(
                 Counter(r.get("git_commit", "not recorded") for r in results).items())) + ".", "",
             "Methods: " + "; ".join(f"`{m}` = {configs[m][0]} {configs[m][1] or '(defaults)'}" for m in methods) + ".",
             ""]
    lines += summary_lines(table, datasets, methods)
    for dataset in datasets:
        here = [m for m in methods if (dataset, m) in table]
        steps = sorted({s for m in here for s in table[(dataset, m)]})
        n_seeds = {m: max(len(c["success_rate"]) for c in table[(dataset, m)].values()) for m in here}
        lines += [f"## {_title(dataset)}", "",
                  "Validation success % (goal reached at any step / held at the last step), mean ± std over seeds;"
                  " V - return: V's mean bias on held-out expert states, in steps.", "",
                  ]
        rows = []
        for step in steps:
            cells = []
            for m in here:
                c = table[(dataset, m)].get(step, {})
                text = f"{_cell(c.get('success_rate'))} / {_cell(c.get('final_success_rate'))}" if c else ""
                if c.get("value_bias"):
                    text += f", V - return {_cell(c['value_bias'], 1.0)}"
                cells.append(text)
            rows.append([str(step), *cells])
        lines += markdown_table(["step", *(f"{m} ({n_seeds[m]} seed{'s' * (n_seeds[m] > 1)})" for m in here)], rows)
        lines.append("")
    md = out_dir / "learning_curves.md"
    write_text(md, "\n".join(lines))
    png = out_dir / "learning_curves.png"
    _plot_grid(table, datasets, methods, png)
    return md, png


SUMMARY_STEPS = (5_000, 10_000, 20_000, 50_000)
FLAT_FROM = 20_000  # the stopping rule's length: the summary checks the curves are flat from here on


def summary_lines(table: dict, datasets: list[str], methods: list[str]) -> list[str]:
    """Success at a few lengths, the mean of every point from FLAT_FROM on, and V's worst bias, per setting."""
    lines = ["## Summary", "",
             f"Validation success % at any step, mean over seeds, at {', '.join(f'{s:,}' for s in SUMMARY_STEPS)} steps;"
             f" the mean of every point from {FLAT_FROM:,} steps on (the stopping rule's budget: a curve that still"
             " climbs past it would show here above the 20k value); the largest |V - return| over all points, in"
             " steps.", ""]
    rows = []
    for dataset in datasets:
        for m in methods:
            cells = table.get((dataset, m))
            if not cells:
                continue
            at = [f"{100 * np.mean(cells[s]['success_rate']):.0f}" if s in cells else "" for s in SUMMARY_STEPS]
            late = [np.mean(c["success_rate"]) for s, c in cells.items() if s >= FLAT_FROM]
            biases = [abs(b) for c in cells.values() for b in c.get("value_bias", [])]
            worst = f"{max(biases):.1f}" if biases and m != "bc" else ""
            mean_late = f"{100 * np.mean(late):.0f}" if late else ""
            rows.append([_title(dataset), m, *at, mean_late, worst])
    header = ["setting", "method", *(f"{s // 1000}k" for s in SUMMARY_STEPS), f"mean from {FLAT_FROM // 1000}k",
              "largest abs V - return"]
    return lines + markdown_table(header, rows) + [""]


def _plot_grid(table: dict, datasets: list[str], methods: list[str], out: Path) -> None:
    """One row per dataset: success (solid any step, dashed at the end) and V's bias, mean over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(datasets), 2, figsize=(11, 3.2 * len(datasets)), squeeze=False)
    for row, dataset in enumerate(datasets):
        ax_s, ax_v = axes[row]
        for i, m in enumerate(methods):
            cells = table.get((dataset, m))
            if not cells:
                continue
            steps = sorted(cells)
            colour = f"C{i % 10}"
            ax_s.plot(steps, [100 * np.mean(cells[s]["success_rate"]) for s in steps], color=colour, marker="o", ms=3,
                      label=m)
            ax_s.plot(steps, [100 * np.mean(cells[s]["final_success_rate"]) for s in steps], color=colour, ls="--", lw=1)
            vs = [s for s in steps if cells[s].get("value_bias")]
            if vs:
                ax_v.plot(vs, [np.mean(cells[s]["value_bias"]) for s in vs], color=colour, marker="o", ms=3, label=m)
        ax_s.set(title=f"{_title(dataset)}: validation success %", ylim=(0, 100), xlabel="training steps")
        ax_v.set(title=f"{_title(dataset)}: V - return on held-out expert states (steps)", xlabel="training steps")
        ax_v.axhline(0, color="k", lw=0.8)
        for ax in (ax_s, ax_v):
            ax.grid(alpha=0.3)
        ax_s.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out, dpi=100)
