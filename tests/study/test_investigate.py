"""The investigation: train-time probes, then eval-time probes on the "defaults" run, on validation seeds."""

import pytest

from tests.study.markdown_rows import has_row
from vins_lerobot.study.investigate import DEFAULTS, EVAL_VARIANTS, TRAIN_VARIANTS, plan_probes, run_probe, write_report
from vins_lerobot.study.jobs import make_study_datasets
from vins_lerobot.study.settings import Profile

TINY = Profile(seeds=1, trials=3, oracle_trials=1, k_oracle=2, steps=10, batch_size=32)


@pytest.mark.slow
def test_probes_run_in_two_phases_and_report(tmp_path):
    make_study_datasets(tmp_path, [("push", 3)], ["clean"])
    train_phase, eval_phase = plan_probes(tmp_path, ["push_3_clean"], seeds=1, trials=3, profile=TINY)
    assert {j.name for j in train_phase} == set(TRAIN_VARIANTS) and {j.kind for j in train_phase} == {"train"}
    assert {j.name for j in eval_phase} == set(EVAL_VARIANTS) and {j.kind for j in eval_phase} == {"eval"}
    k1 = next(j for j in eval_phase if j.name == "k 1 (the BC prior alone)")
    with pytest.raises(FileNotFoundError, match="defaults"):
        run_probe(k1)  # before its checkpoint exists: say which probe makes it
    defaults = next(j for j in train_phase if j.name == DEFAULTS)
    anchored = next(j for j in train_phase if j.name == "NS anchored to the Monte-Carlo return")
    for job in (defaults, anchored, k1):
        result = run_probe(job)
        assert result["summary"]["n_episodes"] == 3 and job.result_path.is_file()
    assert k1.result_path != defaults.result_path
    report = write_report(tmp_path, tmp_path, "profile tiny").read_text()
    assert f"probes measured at git commit {result['commit']};" in report  # the numbers' provenance, by the code
    assert "## push_3_clean" in report and has_row(report, DEFAULTS, "train") and has_row(report, "k 1 (the BC prior alone)", "eval")
