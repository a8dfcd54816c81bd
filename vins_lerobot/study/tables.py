"""The study's tables, charts and raw JSON, from the per-job results under <root>/raw.

Every comparison is paired (study/stats.py): VINS - BC and each ablation - VINS per setting, with a 95%
interval and a verdict, for the goal reached at any step (the paper's measure) and held at the last step.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from vins_lerobot.atomic import write_text
from vins_lerobot.eval.rollout import OUTCOMES, outcome_array
from vins_lerobot.outputs import save_figure
from vins_lerobot.study.markdown import markdown_table
from vins_lerobot.study.records import ranking_percent, searched
from vins_lerobot.study.settings import (
    CURVE_METHODS,
    DEMO_CURVE_METHODS,
    EXPERT,
    MARGIN_METHOD,
    METHODS,
    PAPER,
    PAPER_DATASETS,
    PEER_METHODS,
    PERTURBATIONS,
    RANKING,
    SEARCH_ALWAYS_METHOD,
    SEARCHES,
    TABLE1_METHODS,
    TASK_TITLES,
)
from vins_lerobot.study.stats import difference, difference_of_drops

TABLE2_METHODS = [m for m in METHODS if m not in TABLE1_METHODS]
MEASURES = {"success": "goal reached at any step", "final_success": "goal held at the last step"}
REGIME_ORDER = ("clean", "noisy")


def load_results(root: Path) -> list[dict]:
    from vins_lerobot.study.jobs import current_results

    return current_results(root)


TABLE_SETTINGS = "table settings"  # the key of the (regime, "task_n") pairs that belong in Tables 1-2
DIAGNOSTICS = "diagnostics"  # the key of (regime, "task_n") -> {SEARCHES: {seed: bool}, RANKING: {seed: %}} of VINS


def collect_episodes(results: list[dict]) -> dict:
    """(regime, "task_n", method, perturbation) -> {measure: {seed: per-episode 0/1 array}}; perturbation is
    None or (kind, magnitude). TABLE_SETTINGS -> the settings of the tables (not the demo-count curves' extras)."""
    table: dict = defaultdict(lambda: {m: {} for m in MEASURES})
    table[TABLE_SETTINGS], table[DIAGNOSTICS] = set(), {}
    for r in results:
        job = r["job"]
        setting = (job["regime"], f"{job['task']}_{job['n_demos']}")
        if job.get("part", "tables") == "tables":
            table[TABLE_SETTINGS].add(setting)
            if job["variant"] == "vins" and "search" in r:
                diagnostics = table[DIAGNOSTICS].setdefault(setting, {SEARCHES: {}, RANKING: {}})
                diagnostics[SEARCHES][job["seed"]] = searched(r)
                if (ranking := ranking_percent(r)) is not None:
                    diagnostics[RANKING][job["seed"]] = ranking
        summaries = [(m, None, s) for m, s in r["methods"].items()]
        summaries += [(m, (s["perturbation"]["kind"], s["perturbation"]["magnitude"]), s)
                      for m, rows in r.get("perturbed", {}).items() for s in rows]
        for method, point, summary in summaries:
            episodes = summary.get("episodes")
            if episodes is None:  # a result written before per-episode outcomes were kept
                continue
            for measure in MEASURES:
                table[(*setting, method, point)][measure][job["seed"]] = outcome_array(episodes[measure])
    return table


def _keys(table: dict) -> list[tuple]:
    return [k for k in table if k not in (TABLE_SETTINGS, DIAGNOSTICS)]


def _diagnostic_cells(table: dict, regime: str, dataset: str) -> list[str]:
    """VINS's seeds that chose the search, of those evaluated, and its V(M)'s ranking accuracy (mean over seeds)."""
    d = table.get(DIAGNOSTICS, {}).get((regime, dataset))
    if not d:
        return ["", ""]
    searches = f"{sum(d[SEARCHES].values())} of {len(d[SEARCHES])}"
    return [searches, f"{np.mean(list(d[RANKING].values())):.0f}" if d[RANKING] else ""]


def rates(cell: dict[int, np.ndarray], episodes: int | None = None) -> list[float]:
    """Per-seed success rates (optionally over the first `episodes`), in seed order."""
    return [float(cell[s][:episodes].mean()) for s in sorted(cell)]


def mean_std(values: list[float]) -> tuple[float, float]:
    v = 100 * np.asarray(values)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


def _rate_cell(cell: dict | None, measure: str, episodes: int | None = None) -> str:
    if not cell or not cell[measure]:
        return ""
    values = rates(cell[measure], episodes)
    return "%.1f ± %.1f" % mean_std(values) if len(values) > 1 else "%.1f" % (100 * values[0])


def _diff_cells(table: dict, key_a: tuple, key_b: tuple, measure: str) -> list[str]:
    a, b = table.get(key_a), table.get(key_b)
    d = difference(a[measure], b[measure]) if a and b else None
    return ["", ""] if d is None else [d.cell(), d.verdict]


def _datasets(table: dict, regime: str, methods: list[str], ablations: bool = False) -> list[str]:
    """The tables' datasets (not the demo-count curves' extra points), in the paper's order."""
    order = {f"{t}_{n}": i for i, (t, n) in enumerate(PAPER_DATASETS)}
    keys = {d for (r, d, m, p) in _keys(table) if r == regime and m in methods and p is None
            and (regime, d) in table.get(TABLE_SETTINGS, ()) and not (ablations and d.startswith("reach"))}
    return sorted(keys, key=lambda d: (order.get(d, 99), d))


def _title(dataset: str) -> str:
    task, n = dataset.split("_")
    return f"{TASK_TITLES.get(task, task)} {n}"


def _seeds(table: dict, key: tuple) -> str:
    cell = table.get(key)
    if not cell:
        return ""
    first = cell["success"]
    n = {len(v) for v in first.values()}
    return f"{len(first)} x {'/'.join(str(x) for x in sorted(n))}"


def table1_markdown(table: dict, regime: str) -> str:
    header = ["setting", "seeds x episodes", "measure", "BC", "VINS", "VINS - BC [95% CI]", "verdict",
              f"{SEARCHES} (seeds)", f"{RANKING} (%)", SEARCH_ALWAYS_METHOD, "always on - BC [95% CI]", "verdict", "VINS, search margin 0.1",
              "margin - BC [95% CI]", "verdict", "paper BC", "paper VINS"]
    rows = []
    for d in _datasets(table, regime, TABLE1_METHODS):
        for measure, words in MEASURES.items():
            bc, vins, always, margin = ((regime, d, m, None) for m in ("BC", "VINS", SEARCH_ALWAYS_METHOD,
                                                                        MARGIN_METHOD))
            paper = [PAPER.get(m, {}).get(d) for m in TABLE1_METHODS] if measure == "success" else [None, None]
            rows.append([_title(d), _seeds(table, vins), words, _rate_cell(table.get(bc), measure),
                         _rate_cell(table.get(vins), measure), *_diff_cells(table, vins, bc, measure),
                         *_diagnostic_cells(table, regime, d), _rate_cell(table.get(always), measure), *_diff_cells(table, always, bc, measure),
                         _rate_cell(table.get(margin), measure), *_diff_cells(table, margin, bc, measure),
                         *(_paper_cell(p) for p in paper)])
    return "\n".join(markdown_table(header, rows))


def _paper_cell(paper: tuple[float, float] | None) -> str:
    return f"{paper[0]:.1f} ± {paper[1]:.1f}" if paper else ""


def table2_markdown(table: dict, regime: str) -> str:
    header = ["setting", "method", "seeds x episodes", "measure", "success %", "method - VINS [95% CI]", "verdict",
              "paper"]
    rows = []
    for d in _datasets(table, regime, TABLE2_METHODS, ablations=True):
        vins = (regime, d, "VINS", None)
        for method in TABLE2_METHODS:
            key = (regime, d, method, None)
            if key not in table:
                continue
            for measure, words in MEASURES.items():
                paper = PAPER.get(method, {}).get(d) if measure == "success" else None
                rows.append([_title(d), method, _seeds(table, key), words, _rate_cell(table.get(key), measure),
                             *_diff_cells(table, key, vins, measure), _paper_cell(paper)])
    return "\n".join(markdown_table(header, rows))


def outcome_table(results: list[dict], regime: str) -> str:
    counts: dict = defaultdict(lambda: np.zeros(len(OUTCOMES), dtype=int))
    for r in results:
        if r["job"]["regime"] != regime or r["job"].get("part", "tables") not in ("tables", "demos"):
            continue
        for method, summary in r["methods"].items():
            key = (f"{r['job']['task']}_{r['job']['n_demos']}", method)
            counts[key] += np.array([summary["outcomes"][o] for o in OUTCOMES])
    order = [*METHODS, EXPERT]
    def by_task_count_method(item):
        (dataset, method), _ = item
        task, n = dataset.split("_")
        return task, int(n), order.index(method)

    rows = [[_title(dataset), method, *(str(x) for x in c)]
            for (dataset, method), c in sorted(counts.items(), key=by_task_count_method)]
    return "\n".join(markdown_table(["dataset", "method", *(o.replace("_", " ") for o in OUTCOMES)], rows))


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    save_figure(fig, path)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bar_chart(table: dict, regimes: list[str], methods: list[str], path: Path, title: str,
              ablations: bool = False, peers: bool = False) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(regimes), figsize=(6 * len(regimes), 4), squeeze=False)
    for ax, regime in zip(axes[0], regimes, strict=True):
        datasets = ([d for r, d in peer_settings(table) if r == regime] if peers
                    else _datasets(table, regime, methods, ablations))
        width = 0.8 / max(len(methods), 1)
        for j, method in enumerate(methods):
            stats = [mean_std(rates(table[(regime, d, method, None)]["success"]))
                     if (regime, d, method, None) in table else (np.nan, 0) for d in datasets]
            x = np.arange(len(datasets)) + (j - (len(methods) - 1) / 2) * width
            ax.bar(x, [s[0] for s in stats], width, yerr=[s[1] for s in stats], capsize=3, label=method)
        ax.set_xticks(np.arange(len(datasets)), [_title(d) for d in datasets])
        ax.set_ylim(0, 105)
        ax.set_ylabel("success % (goal reached at any step)")
        ax.set_title(f"{title}: {regime} demonstrations")
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="lower left")
    _save(fig, path)


def demo_counts(table: dict, task: str, regime: str) -> list[int]:
    return sorted({int(d.split("_")[1]) for (r, d, m, p) in _keys(table)
                   if r == regime and d.startswith(f"{task}_") and m in CURVE_METHODS and p is None})


def demos_markdown(table: dict, regimes: list[str]) -> str:
    header = ["task", "demos", "regime", "seeds x episodes", "measure", *DEMO_CURVE_METHODS, "VINS - BC [95% CI]",
              "verdict", "margin - BC [95% CI]", "verdict"]
    rows = []
    for task in sorted({d.split("_")[0] for (_, d, m, _) in _keys(table) if m in CURVE_METHODS} - {"reach"}):
        for regime in regimes:
            for n in demo_counts(table, task, regime):
                d = f"{task}_{n}"
                for measure, words in MEASURES.items():
                    cells = [_rate_cell(table.get((regime, d, m, None)), measure) for m in DEMO_CURVE_METHODS]
                    bc, vins, margin = ((regime, d, m, None) for m in ("BC", "VINS", MARGIN_METHOD))
                    rows.append([TASK_TITLES[task], str(n), regime, _seeds(table, vins), words, *cells,
                                 *_diff_cells(table, vins, bc, measure), *_diff_cells(table, margin, bc, measure)])
    return "\n".join(markdown_table(header, rows))


def demos_chart(table: dict, regimes: list[str], path: Path) -> None:
    plt = _pyplot()
    tasks = [t for t in ("push", "pick") if any(demo_counts(table, t, r) for r in regimes)]
    panels = [(t, r) for t in tasks for r in regimes]
    # one row per measure: on clean Pick the two tell different stories (reached, then left)
    fig, axes = plt.subplots(len(MEASURES), max(1, len(panels)), figsize=(4.2 * max(1, len(panels)), 3.6 * len(MEASURES)),
                             squeeze=False)
    for row, (measure, measure_name) in zip(axes, MEASURES.items(), strict=True):
        for ax, (task, regime) in zip(row, panels, strict=False):
            counts = demo_counts(table, task, regime)
            for method in DEMO_CURVE_METHODS:
                stats = [mean_std(rates(table[(regime, f"{task}_{n}", method, None)][measure]))
                         if (regime, f"{task}_{n}", method, None) in table else (np.nan, 0.0) for n in counts]
                ax.errorbar(counts, [s[0] for s in stats], yerr=[s[1] for s in stats], marker="o", capsize=3, label=method)
            ax.set_xscale("log")
            ax.minorticks_off()  # the log axis's minor labels (3x10^1, ...) would overprint the demo counts
            ax.set_xticks(counts, [str(n) for n in counts])
            ax.set_ylim(0, 105)
            ax.set_xlabel("demonstrations")
            ax.set_ylabel(f"success % ({measure_name.removeprefix('goal ')})")
            ax.set_title(f"{TASK_TITLES[task]}, {regime}")
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="lower right")
    _save(fig, path)


def perturbation_settings(table: dict) -> list[tuple[str, str]]:
    """(regime, "task_n") of every setting with perturbed results, in a stable order."""
    keys = {(r, d) for (r, d, m, p) in _keys(table) if p is not None}
    return sorted(keys, key=lambda k: (k[1], REGIME_ORDER.index(k[0]) if k[0] in REGIME_ORDER else 9))


def _unperturbed_cut(table: dict, key: tuple, perturbed_key: tuple) -> dict | None:
    """The unperturbed outcomes on the seeds and first episodes the perturbed ones used (the zero magnitude)."""
    base, pert = table.get(key), table.get(perturbed_key)
    if not base or not pert:
        return None
    n = min(len(v) for v in pert["success"].values())
    return {m: {s: base[m][s][:n] for s in pert[m] if s in base[m]} for m in MEASURES}


def perturbation_rows(table: dict, methods: list[str] | None = None) -> list[dict]:
    """Per setting, kind and magnitude (0 included): each method's outcomes, and the zero-magnitude baseline."""
    rows = []
    methods = methods or [EXPERT, *CURVE_METHODS]
    for regime, d in perturbation_settings(table):
        for kind in dict.fromkeys(k for k, _ in PERTURBATIONS):
            magnitudes = sorted({p[1] for (r, dd, m, p) in _keys(table) if (r, dd) == (regime, d) and p and p[0] == kind
                                 and m in methods})
            first = {m: (regime, d, m, (kind, magnitudes[0])) for m in methods} if magnitudes else {}
            zero = {m: _unperturbed_cut(table, (regime, d, m, None), first[m]) for m in first}
            rows.append({"regime": regime, "dataset": d, "kind": kind, "magnitude": 0.0, "cells": zero, "zero": zero})
            for mag in magnitudes:
                cells = {m: table.get((regime, d, m, (kind, mag))) for m in methods}
                rows.append({"regime": regime, "dataset": d, "kind": kind, "magnitude": mag, "cells": cells,
                             "zero": zero})
    return rows


def _drop_cells(cells: dict, zero: dict, other: str, measure: str) -> list[str]:
    """VINS's drop - `other`'s drop (paired, against the same episodes unperturbed) and its verdict, in words."""
    d = difference_of_drops(cells["VINS"][measure], zero["VINS"][measure], cells[other][measure], zero[other][measure])
    if d is None:
        return ["", ""]
    return [d.cell(), {"better": "VINS loses less", "worse": "VINS loses more"}.get(d.verdict, d.verdict)]


def perturbation_markdown(rows: list[dict]) -> str:
    methods = [EXPERT, *CURVE_METHODS]
    body = []
    for row in rows:
        cells, zero = row["cells"], row["zero"]
        for measure, words in MEASURES.items():
            rate_cells = [_rate_cell(cells.get(m), measure) for m in methods]
            diff = ["", ""]
            if row["magnitude"] > 0 and all(cells.get(m) and zero.get(m) for m in ("VINS", "BC")):
                diff = _drop_cells(cells, zero, "BC", measure)
            what = "none" if row["magnitude"] == 0 else f"{row['kind']} {row['magnitude']:g} m"
            body.append([f"{_title(row['dataset'])}, {row['regime']}", what, words, *rate_cells, *diff])
    header = ["setting", "perturbation", "measure", *methods, "VINS's drop - BC's drop [95% CI]", "verdict"]
    return "\n".join(markdown_table(header, body))


def perturbation_chart(rows: list[dict], path: Path) -> None:
    plt = _pyplot()
    settings = list(dict.fromkeys((r["dataset"], r["regime"]) for r in rows))
    kinds = list(dict.fromkeys(r["kind"] for r in rows))
    fig, axes = plt.subplots(len(kinds), max(1, len(settings)), figsize=(4 * max(1, len(settings)), 3.4 * len(kinds)),
                             squeeze=False)
    for i, kind in enumerate(kinds):
        for j, (d, regime) in enumerate(settings):
            ax = axes[i][j]
            mine = [r for r in rows if (r["dataset"], r["regime"], r["kind"]) == (d, regime, kind)]
            for method in [EXPERT, *CURVE_METHODS]:
                xs, ys, es = [], [], []
                for r in mine:
                    cell = r["cells"].get(method)
                    if cell and cell["success"]:
                        m, s = mean_std(rates(cell["success"]))
                        xs.append(100 * r["magnitude"])
                        ys.append(m)
                        es.append(s)
                ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, label=method,
                            linestyle="--" if method == EXPERT else "-")
            ax.set_ylim(0, 105)
            ax.set_xlabel(f"{kind} perturbation, cm")
            ax.set_ylabel("success % (any step)")
            ax.set_title(f"{_title(d)}, {regime}")
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="lower left")
    _save(fig, path)


def time_shares(results: list[dict]) -> dict[str, float]:
    """Seconds of work per part (summed over jobs: CPU time of one core each)."""
    total: dict = defaultdict(float)
    for r in results:
        for part, seconds in r.get("seconds", {}).items():
            total[part] += seconds
    return dict(total)


def write_tables(root: Path, meta: dict) -> list[Path]:
    """table1.md, table2.md, demos_curve.md, perturbation.md, outcomes.md, results.json and their charts."""
    root = Path(root)
    results = load_results(root)
    table = collect_episodes(results)
    regimes = [r for r in REGIME_ORDER if any(k[0] == r for k in _keys(table))]
    jobs = f" from the {meta['finished']} of {meta['planned']} planned jobs finished" if "planned" in meta else ""
    header = (f"Profile {meta.get('profile')}; git commit {meta.get('git_commit')}; command `{meta.get('command')}`"
              f"{jobs}.\nSuccess % over 50-step episodes, mean ± std over training seeds; differences are paired (same training"
              " seed index, same evaluation episodes), mean over seeds with a 95% two-level bootstrap interval (training"
              " seeds, then episodes); verdict: better / worse when the interval excludes 0, else no detectable"
              " difference (none from a single training seed, whose interval misses the spread between trainings)."
              " Oracle rows use fewer episodes per seed (seeds x episodes column).\n")
    written = []

    def write(name: str, text: str) -> None:
        write_text(root / name, text)
        written.append(root / name)

    from vins_lerobot.study.jobs import HELDOUT_DEMOS, HELDOUT_SEED

    paper_note = "Paper numbers (HER-policy demonstrations, 10 seeds x 2000 trials, any step) in the paper columns.\n"
    diagnostics_note = (f"{SEARCHES}: the training seeds on which the default's search=auto chose the search (else it acts"
                        f" as BC); {RANKING}: its V through its M, P[V(M(s, a_expert)) > V(M(s, pi_BC(s)))] on every"
                        f" frame of {HELDOUT_DEMOS} held-out clean expert demonstrations of the task (make_demos seed"
                        f" {HELDOUT_SEED}), mean over seeds; 50 is chance.\n")
    write("table1.md", "# Table 1: BC vs VINS\n\n" + header + paper_note + diagnostics_note + "\n" + "\n\n".join(
        f"### {regime} demonstrations\n\n{table1_markdown(table, regime)}" for regime in regimes) + "\n")
    write("table2.md", "# Table 2: ablations, each against VINS\n\n" + header + paper_note + "\n" + "\n\n".join(
        f"### {regime} demonstrations\n\n{table2_markdown(table, regime)}" for regime in regimes) + "\n")
    if regimes:
        for name, methods, title, ablations in (("table1", TABLE1_METHODS, "Table 1: BC vs VINS", False),
                                                ("table2", TABLE1_METHODS + TABLE2_METHODS, "Table 2: ablations", True)):
            bar_chart(table, regimes, methods, root / f"{name}.png", title, ablations)
            written.append(root / f"{name}.png")
    if any(len(demo_counts(table, t, r)) for t in ("push", "pick") for r in regimes):
        write("demos_curve.md", "# Success against the number of demonstrations\n\n" + header + "\n"
              + demos_markdown(table, regimes) + "\n")
        demos_chart(table, regimes, root / "demos_curve.png")
        written.append(root / "demos_curve.png")
    rows = perturbation_rows(table)
    if rows:
        write("perturbation.md", "# Self-correction under perturbation\n\n" + header
              + "Perturbations at step 10 (eval/perturb.py): `gripper M` adds a push of M metres (commanded; the gripper"
                " follows about 65% of it) over 5 steps, `object M` moves the object M metres; the same direction per evaluation episode for every"
                " method. The drop is the success lost against the unperturbed episodes (`none`: the same seeds and"
                " episodes); positive VINS's drop - BC's drop means VINS loses less.\n\n"
              + perturbation_markdown(rows) + "\n")
        perturbation_chart(rows, root / "perturbation.png")
        written.append(root / "perturbation.png")
    outcomes = "\n\n".join(f"### {regime} demonstrations\n\n{outcome_table(results, regime)}" for regime in regimes)
    write("outcomes.md", "# Episode outcomes, summed over training seeds\n\n" + header + "\n" + outcomes + "\n")
    raw = {"meta": meta, "seconds_by_part": time_shares(results),
           "per_seed_success": {f"{r}/{d}/{m}" + (f"/{p[0]}:{p[1]:g}" if p else ""): rates(cell["success"])
                                for (r, d, m, p), cell in sorted(((k, table[k]) for k in _keys(table)), key=lambda kv: str(kv[0]))}}
    write("results.json", json.dumps(raw, indent=1))
    return written


def peer_settings(table: dict) -> list[tuple[str, str]]:
    """(regime, "task_n") of every setting with a peer's unperturbed results, in a stable order."""
    keys = {(r, d) for (r, d, m, p) in _keys(table) if m in PEER_METHODS and p is None}
    return sorted(keys, key=lambda k: (k[1], REGIME_ORDER.index(k[0]) if k[0] in REGIME_ORDER else 9))


def _on_seeds(cell: dict | None, like: dict | None) -> dict | None:
    """`cell` restricted to the training seeds `like` has (BC's and VINS's rows beside a peer with fewer seeds)."""
    if not cell or not like:
        return cell
    return {m: {s: v for s, v in cell[m].items() if s in like[m]} for m in MEASURES}


def peers_markdown(table: dict) -> str:
    """Per setting and peer: BC, VINS and the peer (on the peer's training seeds), VINS - peer with its interval
    and verdict; then, per perturbation, each one's success and VINS's drop - the peer's."""
    rows = []
    for regime, d in peer_settings(table):
        for peer in PEER_METHODS:
            key = (regime, d, peer, None)
            if key not in table:
                continue
            vins = (regime, d, "VINS", None)
            bc_cell, vins_cell = (_on_seeds(table.get((regime, d, m, None)), table[key]) for m in ("BC", "VINS"))
            for measure, words in MEASURES.items():
                rows.append([f"{_title(d)}, {regime}", peer, _seeds(table, key), words, _rate_cell(bc_cell, measure),
                             _rate_cell(vins_cell, measure), _rate_cell(table.get(key), measure),
                             *_diff_cells(table, vins, key, measure)])
    lines = markdown_table(["setting", "peer", "seeds x episodes", "measure", "BC", "VINS", "peer",
                            "VINS - peer [95% CI]", "verdict"], rows)
    perturbed = [r for r in perturbation_rows(table, ["VINS", *PEER_METHODS]) if r["magnitude"] > 0
                 and (r["regime"], r["dataset"]) in peer_settings(table)]
    rows = []
    for row in perturbed:
        cells, zero = row["cells"], row["zero"]
        for peer in PEER_METHODS:
            if not (cells.get(peer) and zero.get(peer) and cells.get("VINS") and zero.get("VINS")):
                continue
            rows.append([f"{_title(row['dataset'])}, {row['regime']}", f"{row['kind']} {row['magnitude']:g} m", peer,
                         _rate_cell(_on_seeds(cells["VINS"], cells[peer]), "success"),
                         _rate_cell(cells[peer], "success"), *_drop_cells(cells, zero, peer, "success")])
    if rows:
        lines += ["", "Under perturbation (success at any step; the drop is against the same seeds and episodes"
                  " unperturbed; positive: VINS loses less):", ""]
        lines += markdown_table(["setting", "perturbation", "peer", "VINS", "peer",
                                 "VINS's drop - peer's drop [95% CI]", "verdict"], rows)
    return "\n".join(lines)


def write_peers(root: Path, meta: dict) -> list[Path]:
    """peers.md and peers.png from every result under <root>/raw (the peers' and the study's own)."""
    root = Path(root)
    table = collect_episodes(load_results(root))
    header = (f"Profile {meta.get('profile')}, {meta.get('peer_seeds')} training seeds per setting; git commit"
              f" {meta.get('git_commit')}; command `{meta.get('command')}`.\n"
              "Success % over 50-step episodes, mean ± std over training seeds; VINS - peer is paired (same training"
              " seed index, same evaluation episodes), mean over seeds with a 95% two-level bootstrap interval;"
              " verdict: better / worse when the interval excludes 0, else no detectable difference. Every method is"
              " trained by the same stopping rule on the same dataset.\n")
    write_text(root / "peers.md", "# Peers: VINS against LeRobot's Diffusion Policy and IQL\n\n" + header + "\n"
               + peers_markdown(table) + "\n")
    regimes = [r for r in REGIME_ORDER if any(k[0] == r for k in peer_settings(table))]
    written = [root / "peers.md"]
    if regimes:
        bar_chart(table, regimes, ["BC", "VINS", *PEER_METHODS], root / "peers.png", "Peers", peers=True)
        written.append(root / "peers.png")
    return written
