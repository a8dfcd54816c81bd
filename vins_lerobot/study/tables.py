"""The study's tables, charts and raw JSON, from the per-job results under <root>/raw."""

from __future__ import annotations

import json
import os
from collections import defaultdict
from pathlib import Path

import numpy as np

from vins_lerobot.eval.rollout import OUTCOMES
from vins_lerobot.study.offline import METHODS, PAPER, TABLE1_METHODS, TASK_TITLES

TABLE2_METHODS = [m for m in METHODS if m not in TABLE1_METHODS]


def load_results(root: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((Path(root) / "raw").glob("*/*/seed*.json"))]


def collect(results: list[dict]) -> dict:
    """(regime, "task_n", method) -> per-seed success rates (any step), sorted by seed."""
    table: dict = defaultdict(list)
    for r in sorted(results, key=lambda r: r["job"]["seed"]):
        job = r["job"]
        for method, summary in r["methods"].items():
            table[(job["regime"], f"{job['task']}_{job['n_demos']}", method)].append(summary["success_rate"])
    return table


def mean_std(values: list[float]) -> tuple[float, float]:
    v = 100 * np.asarray(values)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


def _datasets(table: dict, regime: str, methods: list[str], ablations: bool = False) -> list[str]:
    order = {f"{t}_{n}": i for i, (t, n) in enumerate([("reach", 10), ("pick", 100), ("pick", 200), ("push", 100), ("push", 200)])}
    keys = {d for (r, d, m) in table if r == regime and m in methods and not (ablations and d.startswith("reach"))}
    return sorted(keys, key=lambda d: (order.get(d, 99), d))


def _title(dataset: str) -> str:
    task, n = dataset.split("_")
    return f"{TASK_TITLES.get(task, task)} {n}"


def markdown_table(table: dict, regime: str, methods: list[str], ablations: bool = False) -> str:
    datasets = _datasets(table, regime, methods, ablations)
    lines = ["| method | " + " | ".join(_title(d) for d in datasets) + " |",
             "|---|" + "---|" * len(datasets)]
    for method in methods:
        cells = []
        for d in datasets:
            values = table.get((regime, d, method))
            ours = "" if not values else "%.1f ± %.1f" % mean_std(values)
            paper = PAPER.get(method, {}).get(d)
            cells.append(f"{ours} (paper {paper[0]:.1f} ± {paper[1]:.1f})" if paper and ours else ours)
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def outcome_table(results: list[dict], regime: str) -> str:
    counts: dict = defaultdict(lambda: np.zeros(len(OUTCOMES), dtype=int))
    for r in results:
        if r["job"]["regime"] != regime:
            continue
        for method, summary in r["methods"].items():
            key = (f"{r['job']['task']}_{r['job']['n_demos']}", method)
            counts[key] += np.array([summary["outcomes"][o] for o in OUTCOMES])
    lines = ["| dataset | method | " + " | ".join(o.replace("_", " ") for o in OUTCOMES) + " |",
             "|---|---|" + "---|" * len(OUTCOMES)]
    for (dataset, method), c in sorted(counts.items(), key=lambda kv: (kv[0][0], list(METHODS).index(kv[0][1]))):
        lines.append(f"| {_title(dataset)} | {method} | " + " | ".join(str(x) for x in c) + " |")
    return "\n".join(lines)


def bar_chart(table: dict, regimes: list[str], methods: list[str], path: Path, title: str,
              ablations: bool = False) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(regimes), figsize=(6 * len(regimes), 4), squeeze=False)
    for ax, regime in zip(axes[0], regimes, strict=True):
        datasets = _datasets(table, regime, methods, ablations)
        width = 0.8 / max(len(methods), 1)
        for j, method in enumerate(methods):
            stats = [mean_std(table[(regime, d, method)]) if (regime, d, method) in table else (np.nan, 0)
                     for d in datasets]
            x = np.arange(len(datasets)) + (j - (len(methods) - 1) / 2) * width
            ax.bar(x, [s[0] for s in stats], width, yerr=[s[1] for s in stats], capsize=3, label=method)
        ax.set_xticks(np.arange(len(datasets)), [_title(d) for d in datasets])
        ax.set_ylim(0, 105)
        ax.set_ylabel("success % (goal reached at any step)")
        ax.set_title(f"{title}: {regime} demonstrations")
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def write_tables(root: Path, meta: dict) -> list[Path]:
    """table1.md, table2.md, outcomes.md, results.json and the two charts under `root`."""
    results = load_results(root)
    table = collect(results)
    regimes = [r for r in ("clean", "noisy") if any(k[0] == r for k in table)]
    header = (f"Success % (goal reached at any step within 50 steps), mean ± std over training seeds; "
              f"profile {meta.get('profile')}; git commit {meta.get('git_commit')}; command `{meta.get('command')}`.\n"
              "Paper numbers (HER-policy demonstrations, 10 seeds x 2000 trials) in brackets.\n")
    written = []
    for name, methods, title in (("table1", TABLE1_METHODS, "Table 1: BC vs VINS"),
                                 ("table2", TABLE1_METHODS + TABLE2_METHODS, "Table 2: ablations")):
        ablations = name == "table2"
        body = "\n\n".join(f"### {regime} demonstrations\n\n{markdown_table(table, regime, methods, ablations)}"
                           for regime in regimes)
        path = Path(root) / f"{name}.md"
        path.write_text(f"# {title}\n\n{header}\n{body}\n")
        written.append(path)
        if regimes:
            bar_chart(table, regimes, methods, Path(root) / f"{name}.png", title, ablations)
            written.append(Path(root) / f"{name}.png")
    outcomes = "\n\n".join(f"### {regime} demonstrations\n\n{outcome_table(results, regime)}" for regime in regimes)
    (Path(root) / "outcomes.md").write_text(
        "# Episode outcomes, summed over training seeds\n\n" + header + "\n" + outcomes + "\n")
    written.append(Path(root) / "outcomes.md")
    raw = {"meta": meta, "per_seed_success": {f"{r}/{d}/{m}": v for (r, d, m), v in sorted(table.items())},
           "jobs": results}
    (Path(root) / "results.json").write_text(json.dumps(raw, indent=1))
    written.append(Path(root) / "results.json")
    return written
