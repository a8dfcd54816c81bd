"""The Meta-World table: BC, VINS and VINS w/o negative sampling on MT10's ten tasks and four of the hard set,
from 10 scripted demonstrations a task, clean and noisy, trained by the stopping rule.

Jobs are the offline study's (`study/jobs.py: Job`, part "metaworld"): one (task, regime, variant, training
seed) each, evaluated on the same evaluation seeds (each seed one of the task's goals), resumable.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np

from vins_lerobot.atomic import write_text
from vins_lerobot.envs.metaworld import FAMILY, HARD, MT10
from vins_lerobot.eval.rollout import outcome_array
from vins_lerobot.outputs import save_figure
from vins_lerobot.study.jobs import HELDOUT_DEMOS, HELDOUT_SEED, Job
from vins_lerobot.study.markdown import markdown_table
from vins_lerobot.study.records import ranking_percent, searched
from vins_lerobot.study.settings import (
    METAWORLD_PAPER,
    METAWORLD_PART,
    METAWORLD_SEARCH_ALWAYS,
    METAWORLD_SEARCH_ALWAYS_200,
    RANKING,
    SEARCHES,
    Profile,
)
from vins_lerobot.study.stats import difference, mean_of_differences

METAWORLD_TASKS = MT10 + HARD
METAWORLD_DEMOS = 10
METAWORLD_VARIANTS = ("bc", "vins", "vins_always", "vins_no_ns", "vins_paper")
NO_NS = "VINS w/o negative sampling"
METAWORLD_METHODS = ["BC", "VINS", METAWORLD_SEARCH_ALWAYS, NO_NS, METAWORLD_PAPER, METAWORLD_SEARCH_ALWAYS_200]
# (method, baseline), paired: each VINS against BC; the ablation against the VINS it ablates; the preset's k = 50
# against the paper's 200 on the same checkpoints.
COMPARED = [("VINS", "BC"), (METAWORLD_SEARCH_ALWAYS, "BC"), (METAWORLD_PAPER, "BC"), (NO_NS, "VINS"),
            (METAWORLD_SEARCH_ALWAYS, METAWORLD_SEARCH_ALWAYS_200)]
# Meta-World's protocol: 50 evaluation episodes a task and seed. 5,000 steps are 256 passes over the 5,000 frames
# of 10 demonstrations; the stopping rule validates twice on 10 episodes of 500 steps.
METAWORLD_PROFILE = Profile(seeds=3, trials=50, steps=5000, eval_freq=2500, eval_episodes=10, perturb_seeds=0,
                            demo_counts=())


def plan_metaworld(root: Path, tasks: list[str], regimes: list[str], profile: Profile,
                   n_demos: int = METAWORLD_DEMOS) -> list[Job]:
    """BC and VINS first, then the search that is always on, the ablation and the paper's VINS; each regime by regime
    (clean first), seed by seed, every task: a partial run covers every task's headline comparison in both regimes,
    then its intervals, before it adds the other rows."""
    p = asdict(profile)
    groups = [("bc", "vins"), ("vins_always",), ("vins_no_ns",), ("vins_paper",)]
    return [Job(f"{FAMILY}/{task}", n_demos, regime, variant, seed, str(root), p, part=METAWORLD_PART)
            for group in groups for regime in regimes for seed in range(profile.seeds) for task in tasks
            for variant in group]


def load_metaworld_results(root: Path) -> list[dict]:
    """Every finished Meta-World job's result under root/raw."""
    from vins_lerobot.study.jobs import current_results

    return current_results(root, "metaworld_*/*/seed*.json")


# The rows whose V the diagnostic table shows; "search always on" trains its V by the default's objective.
RANKED_VARIANTS = {"vins": "VINS", "vins_always": METAWORLD_SEARCH_ALWAYS, "vins_no_ns": NO_NS,
                   "vins_paper": METAWORLD_PAPER}


def collect(root: Path) -> dict:
    """(regime, task, method) -> {measure: {seed: per-episode 0/1 array}}; (regime, task, SEARCHES) -> {seed: whether
    the default VINS searches}."""
    return collect_results(load_metaworld_results(root))


def collect_results(results: list[dict]) -> dict:
    """`collect` of a list of job results."""
    table: dict = {}
    for r in results:
        job = r["job"]
        if job["variant"] == "vins" and "search" not in r:
            continue  # a VINS from before search=auto: not the default's row
        task = job["task"].removeprefix(f"{FAMILY}/")
        if job["variant"] == "vins":
            table.setdefault((job["regime"], task, SEARCHES), {})[job["seed"]] = searched(r)
        if (ranking := ranking_percent(r)) is not None:
            table.setdefault((job["regime"], task, RANKING), {}).setdefault(job["variant"], {})[job["seed"]] = ranking
        for method, summary in r["methods"].items():
            cell = table.setdefault((job["regime"], job["task"].removeprefix(f"{FAMILY}/"), method),
                                    {"success": {}, "final_success": {}})
            for measure in cell:
                cell[measure][job["seed"]] = outcome_array(summary["episodes"][measure])
    return table


MEASURES = {"success": "at any step", "final_success": "held at the last step"}


def rate(cell: dict, measure: str, seeds: set | None = None) -> float:
    """The mean over training seeds (those of `seeds` it has, where given) of each seed's success rate, in %."""
    values = [v for s, v in cell[measure].items() if seeds is None or s in seeds] or list(cell[measure].values())
    return float(np.mean([100 * v.mean() for v in values]))


def _rate(cell: dict | None, measure: str, seeds: set | None = None) -> str:
    return f"{rate(cell, measure, seeds):.0f}" if cell else ""


def regime_markdown(table: dict, regime: str, tasks: list[str]) -> list[str]:
    methods = METAWORLD_METHODS
    rows = [t for t in tasks if all((regime, t, m) in table for m in methods[:2])]
    if not rows:
        return [f"No finished {regime} jobs yet."]
    lines = []
    for measure, label in MEASURES.items():
        lines += [f"**Success {label}** (%, mean over training seeds; each difference paired by seed and episode,"
                  " 95% interval)", ""]
        body = []
        diffs: dict[tuple, dict[str, np.ndarray]] = {pair: {} for pair in COMPARED}  # -> task -> (seeds, episodes)
        for task in rows:
            cells, size = [], ""
            for m, base in COMPARED:
                other, reference = table.get((regime, task, m)), table.get((regime, task, base))
                d = difference(other[measure], reference[measure]) if other and reference else None
                if d is None:
                    cells += ["", ""]
                    continue
                size = size or f"{d.n_seeds} x {d.n_episodes}"
                common = sorted(set(other[measure]) & set(reference[measure]))
                n = d.n_episodes
                diffs[(m, base)][task] = np.stack([other[measure][s][:n] - reference[measure][s][:n] for s in common])
                cells += [d.cell(), d.verdict]
            headline = set(table[(regime, task, methods[1])][measure])  # each rate over VINS's seeds: like with like
            rates = [_rate(table.get((regime, task, m)), measure, headline) for m in methods]
            searches = table.get((regime, task, SEARCHES), {})
            body.append([task, size, f"{sum(searches.values())} of {len(searches)}" if searches else "",
                         _ranking(table, regime, task, "vins"), *rates, *cells])
        complete = [t for t in rows if t in diffs[COMPARED[0]]]  # the headline's tasks; each mean compares like with like
        if len(complete) > 1:
            avg = [f"{np.mean([rate(table[(regime, t, m)], measure, set(table[(regime, t, methods[1])][measure])) for t in complete]):.0f}"
                   if all((regime, t, m) in table for t in complete) else "" for m in methods]
            cells = []
            for pair in COMPARED:
                if all(t in diffs[pair] for t in complete):
                    d = mean_of_differences([diffs[pair][t] for t in complete])
                    cells += [d.cell(), d.verdict]
                else:  # a row still running: no mean over fewer tasks than the headline's
                    cells += ["", ""]
            body.append([f"**mean over {len(complete)} tasks**", "", "", _ranking(table, regime, None, "vins", complete),
                         *avg, *cells])
        compared = (x for m, base in COMPARED for x in (f"{m} - {base}", "verdict"))
        header = ["task", "seeds x episodes", f"{SEARCHES} (seeds)", f"{RANKING} (%, VINS's V)", *methods, *compared]
        lines += markdown_table(header, body) + [""]
    return lines + ranking_markdown(table, regime, rows)


def _ranking(table: dict, regime: str, task: str | None, variant: str, tasks: list[str] | None = None) -> str:
    """The mean over seeds of a variant's ranking accuracy on one task, or its mean over `tasks` (every one measured)."""
    cells = [table.get((regime, t, RANKING), {}).get(variant) for t in (tasks or [task])]
    if not all(cells):
        return ""
    return f"{np.mean([np.mean(list(c.values())) for c in cells]):.0f}"


def ranking_markdown(table: dict, regime: str, tasks: list[str]) -> list[str]:
    """The diagnostic table: each VINS row's V through M, P[V(M(s, a_expert)) > V(M(s, pi_BC(s)))] on held-out
    expert frames, beside whether the default chose the search."""
    variants = [v for v in RANKED_VARIANTS if any(v in table.get((regime, t, RANKING), {}) for t in tasks)]
    if not variants:
        return []
    body = [[t, *(_ranking(table, regime, t, v) for v in variants),
             *([f"{sum(s.values())} of {len(s)}"] if (s := table.get((regime, t, SEARCHES))) else [""])] for t in tasks]
    body.append([f"**mean over {len(tasks)} tasks**", *(_ranking(table, regime, None, v, tasks) for v in variants), ""])
    return [f"**{RANKING}**: each row's V through its M, P[V(M(s, a_expert)) > V(M(s, pi_BC(s)))] on every frame of"
            f" {HELDOUT_DEMOS} held-out clean expert demonstrations of the task (make_demos seed {HELDOUT_SEED}; %, mean"
            " over training seeds; 50 is chance). A mean is left blank until every task has one.", "",
            *markdown_table(["task", *(RANKED_VARIANTS[v] for v in variants), f"{SEARCHES} (seeds)"], body), ""]


def write_metaworld(root: Path, out_dir: Path, header: str, tasks: list[str] = METAWORLD_TASKS,
                    regimes: tuple[str, ...] = ("clean", "noisy")) -> list[Path]:
    """results/metaworld.md and metaworld.png from every finished job under root/raw."""
    table = collect(root)
    lines = [header, ""]
    for regime in regimes:
        lines += [f"## {regime.capitalize()} demonstrations", "", *regime_markdown(table, regime, tasks)]
    md, png = Path(out_dir) / "metaworld.md", Path(out_dir) / "metaworld.png"
    write_text(md, "\n".join(lines).rstrip() + "\n")
    chart(table, tasks, regimes, png)
    return [md, png]


def chart(table: dict, tasks: list[str], regimes: tuple[str, ...], path: Path) -> None:
    """Success at any step (bars) and held at the end (dots) per task, one panel per regime."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    regimes = tuple(r for r in regimes if any(k[0] == r for k in table)) or regimes[:1]  # no empty panels
    fig, axes = plt.subplots(len(regimes), 1, figsize=(13, 4.2 * len(regimes)), squeeze=False)
    width = 0.8 / len(METAWORLD_METHODS)
    for ax, regime in zip(axes[:, 0], regimes, strict=True):
        shown = [t for t in tasks if (regime, t, METAWORLD_METHODS[0]) in table]
        x = np.arange(len(shown))
        for i, method in enumerate(METAWORLD_METHODS):
            for measure, style in (("success", "bar"), ("final_success", "dot")):
                values = [rate(table[(regime, t, method)], measure) if (regime, t, method) in table else np.nan
                          for t in shown]
                pos = x + (i - (len(METAWORLD_METHODS) - 1) / 2) * width
                if style == "bar":
                    ax.bar(pos, values, width, color=f"C{i}", label=f"{method} (any step)")
                else:
                    ax.plot(pos, values, "k.", ms=5, label="held at the last step" if i == 0 else None)
        ax.set_xticks(x, [t.removesuffix("-v3") for t in shown], rotation=30, ha="right", fontsize=8)
        ax.set(ylabel="success %", ylim=(0, 100), title=f"Meta-World, 10 {regime} demonstrations")
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=5, loc="lower center", bbox_to_anchor=(0.5, 1.1))
    fig.tight_layout()
    save_figure(fig, path)
