"""A dataset written by someone else: the study's demonstrations re-saved as a user would, and the part that trains
BC and VINS on it with no policy flags and no env."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.study.markdown_rows import has_row

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def reach_demos(tmp_path_factory):
    from vins_lerobot.data.demos import DemoConfig, make_demos

    out = tmp_path_factory.mktemp("mw") / "metaworld_reach-v3_2_noisy"
    make_demos(DemoConfig(task="metaworld/reach-v3", n=2, seed=0, noise=0.2, out=out), progress=False)
    return out


def test_the_foreign_copy_has_generic_names_no_provenance_and_stops_at_success(reach_demos, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vins_lerobot.data.check import dataset_env_id
    from vins_lerobot.policies.transitions import read_columns
    from vins_lerobot.study.foreign import state_parts, write_foreign_dataset

    out = write_foreign_dataset(reach_demos, tmp_path / "foreign")
    ds = LeRobotDataset("user/foreign", root=out)
    assert set(ds.meta.features) - {"timestamp", "frame_index", "episode_index", "index", "task_index"} == {
        "observation.state", "action"}
    assert ds.meta.features["observation.state"]["names"] is None and ds.meta.robot_type is None
    assert dataset_env_id(out) is None and not (out.parent / "foreign.partial").exists()
    src = read_columns(reach_demos, ["index", "episode_index", "next.success", "action", *state_parts(reach_demos)])
    for e in range(2):
        rows = np.flatnonzero(src["episode_index"] == e)
        first = rows[np.flatnonzero(src["next.success"][rows].reshape(-1))[0]]
        ep = ds.meta.episodes[e]
        assert ep["length"] == first - rows[0] + 1 < len(rows)  # cut at the first success
    frame = ds[0]
    expected = np.concatenate([src[k][0] for k in state_parts(reach_demos)])
    assert np.allclose(frame["observation.state"].numpy(), expected) and np.allclose(frame["action"], src["action"][0])


@pytest.mark.slow
def test_cli_trains_bc_and_vins_with_no_flags_and_writes_the_table(tmp_path):
    args = [sys.executable, str(ROOT / "pipelines/reproduce.py"), "foreign", "--metaworld_tasks", "reach-v3",
            "--regimes", "noisy", "--seeds", "2", "--trials", "2", "--steps", "20", "--workers", "1", "--out",
            str(tmp_path / "out")]
    first = subprocess.run(args, capture_output=True, text=True, timeout=900)
    assert first.returncode == 0, first.stderr[-3000:]
    table = (tmp_path / "out/foreign.md").read_text()
    assert has_row(table, "reach-v3", "2 x 2") and "core-hours" in table and "git commit" in table
    vins = json.loads((tmp_path / "out/foreign/raw/foreign_reach-v3_noisy/vins/seed0.json").read_text())
    config = json.loads((Path(vins["methods"]["VINS"]["policy_path"]) / "config.json").read_text())
    assert config["search"] == "auto" and config["search_reason"] == vins["search"]["search_reason"]
    assert config["search_reason"].startswith("held-out demonstrations (2 episodes")  # no env: held-out episodes
    assert config["state_names"][0] == "observation.state[0]"
    assert vins["job"]["steps"] == 20 and "for 20 steps" in table
    again = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "4 foreign-dataset jobs, 4 already done" in again.stdout
    other_regime = [*args[:args.index("--regimes") + 1], "clean", *args[args.index("--seeds"):], "--tables_only"]
    rewritten = subprocess.run(other_regime, capture_output=True, text=True, timeout=300)
    assert rewritten.returncode == 0, rewritten.stderr[-3000:]
    kept = (tmp_path / "out/foreign.md").read_text()  # a run of one regime keeps the other's table
    assert has_row(kept, "reach-v3", "2 x 2") and "No finished clean jobs yet." in kept
    # Results of other training steps are refused before any work, never mixed into one table.
    stamp = (tmp_path / "out/foreign/raw/foreign_reach-v3_noisy/bc/seed0.json").stat().st_mtime_ns
    other_steps = [*args[:args.index("--steps") + 1], "30", *args[args.index("--steps") + 2:]]
    refused = subprocess.run(other_steps, capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert "holds results of other --trials or --steps" in refused.stderr.strip().splitlines()[-1]
    assert (tmp_path / "out/foreign/raw/foreign_reach-v3_noisy/bc/seed0.json").stat().st_mtime_ns == stamp
