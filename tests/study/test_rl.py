"""The RL table reports both success measures per method, from the raw per-seed results."""

import json

from vins_lerobot.study.rl import write_rl_results


def point(steps, reached, held):
    return {"env_steps": steps, "success_rate": reached, "final_success_rate": held}


def test_the_table_has_any_step_and_last_step_success_with_the_spread_over_seeds(tmp_path):
    for seed, (reached, held) in enumerate([(0.6, 0.2), (0.8, 0.4)]):
        path = tmp_path / "rl/raw/push/vins_rl" / f"seed{seed}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        curve = [point(s, reached, held) for s in (0, 20_000, 50_000, 100_000)]
        path.write_text(json.dumps({"job": {"task": "push", "method": "vins_rl"}, "curve": curve}))
    short = tmp_path / "rl/raw/push/sac_her/seed0.json"  # stopped at 2e4: later cells stay empty
    short.parent.mkdir(parents=True)
    short.write_text(json.dumps({"job": {"task": "push", "method": "sac_her"},
                                 "curve": [point(0, 0.1, 0.0), point(20_000, 0.3, 0.1)]}))
    table, png = write_rl_results(tmp_path, tmp_path / "out", "test")
    text = table.read_text()
    reached, held = text.split("### goal held at the last step")
    assert "| VINS+RL | 2 | 70.0 ± 14.1 | 70.0 ± 14.1 | 70.0 ± 14.1 | 70.0 ± 14.1 |" in reached
    assert "| VINS+RL | 2 | 30.0 ± 14.1 | 30.0 ± 14.1 | 30.0 ± 14.1 | 30.0 ± 14.1 |" in held
    assert "| SAC + HER | 1 | 10.0 | 30.0 | - | - |" in reached
    assert "| SAC + HER | 1 | 0.0 | 10.0 | - | - |" in held
    assert "## pick" not in text and png.is_file()
