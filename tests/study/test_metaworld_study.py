"""The Meta-World table: its plan, the mean over tasks with its interval, and the CLI end to end."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.study.markdown_rows import has_row
from vins_lerobot.study.metaworld import METAWORLD_METHODS, METAWORLD_PROFILE, plan_metaworld, regime_markdown
from vins_lerobot.study.stats import bootstrap_mean, mean_of_differences

ROOT = Path(__file__).resolve().parents[2]


def test_plan_covers_every_task_of_a_seed_before_the_next_seed(tmp_path):
    jobs = plan_metaworld(tmp_path, ["reach-v3", "push-v3"], ["clean", "noisy"], METAWORLD_PROFILE)
    assert len(jobs) == 2 * 2 * 3 * METAWORLD_PROFILE.seeds
    first = jobs[:4]
    assert {j.task for j in first} == {"metaworld/reach-v3", "metaworld/push-v3"} and {j.seed for j in first} == {0}
    assert [j.variant for j in first] == ["bc", "vins", "bc", "vins"]
    # BC vs VINS at every seed before the ablation
    assert {j.variant for j in jobs[:4 * METAWORLD_PROFILE.seeds]} == {"bc", "vins"}
    assert jobs[4 * METAWORLD_PROFILE.seeds].variant == "vins_no_ns"
    assert all(j.regime == "clean" for j in jobs[:len(jobs) // 2])  # the clean table fills first
    assert jobs[0].methods() == ["BC"] and jobs[1].methods() == ["VINS", "VINS, search radius 0.03", "VINS, k = 50"]
    assert jobs[-1].methods() == ["VINS w/o negative sampling"]
    assert jobs[0].dataset == "metaworld_reach-v3_10_clean" and jobs[0].perturbations() == []


def test_the_table_has_a_row_a_task_and_the_mean_over_tasks():
    ones, zeros = np.ones(4), np.zeros(4)
    cell = lambda a, b: {"success": {0: a, 1: b}, "final_success": {0: zeros, 1: zeros}}  # noqa: E731
    table = {("clean", task, m): cell(ones, ones if m in ("BC", "VINS, k = 50") else zeros)
             for task in ("reach-v3", "push-v3") for m in METAWORLD_METHODS}
    text = "\n".join(regime_markdown(table, "clean", ["reach-v3", "push-v3", "door-open-v3"]))
    # BC and k = 50 100%, the other VINS rows 50%: VINS and the radius -50 points against BC, k = 50 +50 against
    # VINS, on each task paired over 2 seeds x 4 episodes, and in the mean
    header = next(line for line in text.splitlines() if line.startswith("| task"))
    assert "VINS - BC" in header and "VINS, search radius 0.03 - BC" in header and "VINS, k = 50 - VINS" in header
    none = "no detectable difference"
    assert has_row(text, "reach-v3", "2 x 4", "100", "50", "50", "50", "100", "-50.0 [-100.0, +0.0]", none,
                   "-50.0 [-100.0, +0.0]", none, "+50.0 [+0.0, +100.0]")
    assert has_row(text, "push-v3", "2 x 4", "100", "50", "50", "50", "100")
    assert has_row(text, "**mean over 2 tasks**", "", "100", "50", "50", "50", "100")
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
            "--eval_episodes", "1", "--workers", "2", "--out", str(tmp_path / "out")]
    first = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert first.returncode == 0, first.stderr[-3000:]
    table = (tmp_path / "out/metaworld.md").read_text()
    assert has_row(table, "reach-v3", "2 x 2") and "core-hours" in table and "git commit" in table
    assert (tmp_path / "out/metaworld.png").is_file()
    raw = sorted((tmp_path / "out/metaworld/raw").glob("*/*/seed*.json"))
    assert len(raw) == 6
    # The study's VINS searches the paper's 200 candidates; the preset's 50 is its own row on the same checkpoint.
    vins = json.loads((tmp_path / "out/metaworld/raw/metaworld_reach-v3_10_clean/vins/seed0.json").read_text())
    config = json.loads((Path(vins["methods"]["VINS"]["policy_path"]) / "config.json").read_text())
    assert config["n_candidates"] == 200 and vins["methods"]["VINS, k = 50"]["overrides"] == {"n_candidates": 50}
    again = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "6 Meta-World jobs, 6 already done" in again.stdout


def test_the_studys_ks_are_the_presets():
    from vins_lerobot.policies.presets import DEFAULT_N_CANDIDATES, METAWORLD_N_CANDIDATES
    from vins_lerobot.study.settings import METAWORLD_EXTRA_METHODS, METAWORLD_PRESET_SEARCH, METAWORLD_VINS_FIELDS

    assert METAWORLD_VINS_FIELDS == {"n_candidates": DEFAULT_N_CANDIDATES}
    assert METAWORLD_EXTRA_METHODS[METAWORLD_PRESET_SEARCH][1] == {"n_candidates": METAWORLD_N_CANDIDATES}
    assert METAWORLD_PRESET_SEARCH == f"VINS, k = {METAWORLD_N_CANDIDATES}"
