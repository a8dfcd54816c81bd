"""The Meta-World table: its plan, the mean over tasks with its interval, and the CLI end to end."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.study.markdown_rows import has_row
from vins_lerobot.study.metaworld import (
    METAWORLD_METHODS,
    METAWORLD_PROFILE,
    RANKING,
    SEARCHES,
    plan_metaworld,
    regime_markdown,
)
from vins_lerobot.study.stats import bootstrap_mean, mean_of_differences

ROOT = Path(__file__).resolve().parents[2]


def test_plan_covers_every_task_of_a_seed_before_the_next_seed(tmp_path):
    jobs = plan_metaworld(tmp_path, ["reach-v3", "push-v3"], ["clean", "noisy"], METAWORLD_PROFILE)
    seeds = METAWORLD_PROFILE.seeds
    assert len(jobs) == 2 * 2 * 5 * seeds
    first = jobs[:4]
    assert {j.task for j in first} == {"metaworld/reach-v3", "metaworld/push-v3"} and {j.seed for j in first} == {0}
    assert [j.variant for j in first] == ["bc", "vins", "bc", "vins"]
    # BC vs VINS at every seed, clean then noisy, before any other row
    headline = jobs[:2 * 4 * seeds]
    assert {j.variant for j in headline} == {"bc", "vins"} and [j.regime for j in headline[::4 * seeds]] == ["clean", "noisy"]
    assert [j.variant for j in jobs[2 * 4 * seeds::2 * 2 * seeds]] == ["vins_always", "vins_no_ns", "vins_paper"]
    assert jobs[0].methods() == ["BC"] and jobs[1].methods() == ["VINS"]
    by_variant = {j.variant: j.methods() for j in jobs}
    assert by_variant["vins_always"] == ["VINS, search always on", "VINS, search always on, k = 200"]
    assert by_variant["vins_paper"] == ["VINS (paper)"]
    assert by_variant["vins_no_ns"] == ["VINS w/o negative sampling"]
    assert jobs[0].dataset == "metaworld_reach-v3_10_clean" and jobs[0].perturbations() == []


def test_the_table_has_a_row_a_task_the_mean_over_tasks_and_what_the_default_chose():
    ones, zeros = np.ones(4), np.zeros(4)
    cell = lambda a, b: {"success": {0: a, 1: b}, "final_success": {0: zeros, 1: zeros}}  # noqa: E731
    table = {("clean", task, m): cell(ones, ones if m in ("BC", "VINS") else zeros)
             for task in ("reach-v3", "push-v3") for m in METAWORLD_METHODS if m != "VINS (paper)"}
    table[("clean", "reach-v3", SEARCHES)] = {0: True, 1: False}
    table[("clean", "push-v3", SEARCHES)] = {0: False, 1: False}
    table[("clean", "reach-v3", RANKING)] = {"vins": {0: 60.0, 1: 40.0}, "vins_paper": {0: 30.0}}
    table[("clean", "push-v3", RANKING)] = {"vins": {0: 70.0, 1: 70.0}}
    text = "\n".join(regime_markdown(table, "clean", ["reach-v3", "push-v3", "door-open-v3"]))
    # BC and VINS 100%, the other rows 50%: level, -50 against BC, -50 against VINS, level between the two ks, on each
    # task paired over 2 seeds x 4 episodes, and in the mean; the paper's row has not run, so it has no mean
    header = next(line for line in text.splitlines() if line.startswith("| task"))
    assert "VINS - BC" in header and "VINS, search always on - BC" in header and "VINS (paper) - BC" in header
    assert "VINS w/o negative sampling - VINS" in header and "VINS searches (seeds)" in header
    assert "VINS, search always on - VINS, search always on, k = 200" in header
    none = "no detectable difference"
    level, lower = ("+0.0 [+0.0, +0.0]", none), ("-50.0 [-100.0, +0.0]", none)
    assert has_row(text, "reach-v3", "2 x 4", "1 of 2", "50", "100", "100", "50", "50", "", "50", *level, *lower, "",
                   "", *lower, *level)
    assert has_row(text, "push-v3", "2 x 4", "0 of 2", "70", "100", "100", "50", "50", "", "50")
    assert has_row(text, "**mean over 2 tasks**", "", "", "60", "100", "100", "50", "50", "", "50", *level, *lower, "",
                   "", *lower, *level)
    # the diagnostic table: each measured V's ranking accuracy, its mean only where every task has one
    diagnostic = text[text.index(f"**{RANKING}**"):]
    assert has_row(diagnostic, "reach-v3", "50", "30", "1 of 2") and has_row(diagnostic, "push-v3", "70", "", "0 of 2")
    assert has_row(diagnostic, "**mean over 2 tasks**", "60", "", "")
    assert not has_row(text, "door-open-v3") and "No finished" not in text
    assert regime_markdown(table, "noisy", ["reach-v3"]) == ["No finished noisy jobs yet."]


def test_mean_over_tasks_is_the_mean_of_their_differences_and_its_interval_covers_it():
    rng = np.random.default_rng(0)
    exact = [np.full((3, 50), 0.2), np.full((3, 50), 0.4)]
    d = mean_of_differences(exact)
    assert (d.mean, d.low, d.high) == pytest.approx((30.0, 30.0, 30.0))
    # Bernoulli differences of known means: the interval covers the mean over tasks at about its nominal rate.
    covered = 0
    for _ in range(100):
        diffs = [rng.binomial(1, p, (3, 50)) - rng.binomial(1, 0.5, (3, 50)) for p in (0.6, 0.7, 0.5)]
        m = mean_of_differences(diffs, n_boot=400, seed=int(rng.integers(1 << 30)))
        covered += m.low <= 10.0 <= m.high
    assert 85 <= covered <= 100
    one = mean_of_differences([exact[0] + rng.normal(0, 0.1, (3, 50))])
    assert one.mean == pytest.approx(bootstrap_mean(exact[0]).mean, abs=2)


@pytest.mark.slow
def test_cli_trains_evaluates_resumes_and_writes_the_table(tmp_path):
    args = [sys.executable, str(ROOT / "pipelines/reproduce.py"), "metaworld", "--metaworld_tasks", "reach-v3",
            "--regimes", "clean", "--seeds", "2", "--trials", "2", "--steps", "10", "--eval_freq", "10",
            "--eval_episodes", "1", "--workers", "1", "--out", str(tmp_path / "out")]
    first = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert first.returncode == 0, first.stderr[-3000:]
    table = (tmp_path / "out/metaworld.md").read_text()
    assert has_row(table, "reach-v3", "2 x 2") and "core-hours" in table and "git commit" in table
    assert (tmp_path / "out/metaworld.png").is_file()
    raw = sorted((tmp_path / "out/metaworld/raw").glob("*/*/seed*.json"))
    assert len(raw) == 10
    # The default VINS searches the preset's 50 candidates where it searches, and records what it chose and why; the
    # paper's VINS and the search always on train with the paper's 200 and always search.
    vins = json.loads((tmp_path / "out/metaworld/raw/metaworld_reach-v3_10_clean/vins/seed0.json").read_text())
    config = json.loads((Path(vins["methods"]["VINS"]["policy_path"]) / "config.json").read_text())
    assert config["n_candidates"] == 50 and config["search"] == "auto" and vins["search"]["search_reason"]
    assert vins["search"]["search_reason"].startswith("validation at step 10 on 1 episodes")
    always = json.loads((tmp_path / "out/metaworld/raw/metaworld_reach-v3_10_clean/vins_always/seed0.json").read_text())
    config = json.loads((Path(always["methods"]["VINS, search always on"]["policy_path"]) / "config.json").read_text())
    assert config["n_candidates"] == 200 and config["search"] == "on"
    assert always["methods"]["VINS, search always on"]["overrides"] == {"n_candidates": 50}
    paper = json.loads((tmp_path / "out/metaworld/raw/metaworld_reach-v3_10_clean/vins_paper/seed0.json").read_text())
    config = json.loads((Path(paper["methods"]["VINS (paper)"]["policy_path"]) / "config.json").read_text())
    assert (config["search"], config["clip_targets"], config["mc_value_weight"]) == ("on", False, 0.0)
    # Each VINS row reports its V's ranking accuracy on the task's held-out expert frames, in the table too.
    assert {"ranking_accuracy", "dataset", "frames"} <= set(vins["heldout_ranking"])
    assert 0 <= vins["heldout_ranking"]["ranking_accuracy"] <= 1 and vins["heldout_ranking"]["frames"] > 0
    assert all("heldout_ranking" in r for r in (always, paper)) and f"**{RANKING}**" in table
    again = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "10 Meta-World jobs, 10 already done" in again.stdout
    # A finished job without the diagnostic gets it from its checkpoint, neither retrained nor evaluated again.
    path = tmp_path / "out/metaworld/raw/metaworld_reach-v3_10_clean/vins/seed0.json"
    path.write_text(json.dumps({k: v for k, v in vins.items() if k != "heldout_ranking"}))
    third = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert third.returncode == 0 and "10 Meta-World jobs, 9 already done" in third.stdout, third.stderr[-2000:]
    mended = json.loads(path.read_text())
    assert mended["heldout_ranking"]["ranking_accuracy"] == vins["heldout_ranking"]["ranking_accuracy"]
    assert mended["methods"] == vins["methods"] and mended["train_losses"] == vins["train_losses"]


def test_the_studys_ks_are_the_presets():
    from vins_lerobot.policies.presets import DEFAULT_N_CANDIDATES, METAWORLD_N_CANDIDATES
    from vins_lerobot.study.settings import METAWORLD_EXTRA_METHODS, METAWORLD_EXTRA_VARIANTS, METAWORLD_SEARCH_ALWAYS

    assert {v[1]["n_candidates"] for v in METAWORLD_EXTRA_VARIANTS.values()} == {DEFAULT_N_CANDIDATES}
    assert METAWORLD_EXTRA_METHODS[METAWORLD_SEARCH_ALWAYS][1] == {"n_candidates": METAWORLD_N_CANDIDATES}
