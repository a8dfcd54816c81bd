"""Rerun replay as a user runs it: recordings read back, value maps checked against V, bad input refused."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rerun.dataframe as rdf

from tests.conftest import small_train_config
from vins_lerobot.checkpoints import load_policy
from vins_lerobot.data.features import OBS_GOAL, OBS_STATE, observation_frames
from vins_lerobot.envs.fetch import GRIP_POS, OBJECT_POS, OBJECT_REL_POS, get_task, make_env
from vins_lerobot.replay.replay import ReplayError, parse_episodes
from vins_lerobot.replay.value_map import grid_states, value_map, values_of
from vins_lerobot.training.in_memory import train

ROOT = Path(__file__).resolve().parents[2]
SCENE = ["scene/table", "scene/gripper", "scene/goal", "scene/object", "scene/gripper_trail", "scene/object_trail",
         "scene/action"]
PLOTS = ["plots/action/dx", "plots/action/dy", "plots/action/dz", "plots/action/gripper", "plots/reward",
         "plots/success", "plots/distance_to_goal"]


def replay(*args):
    return subprocess.run([sys.executable, str(ROOT / "pipelines/replay.py"), *map(str, args)],
                          capture_output=True, text=True, timeout=600)


def entities(path: Path) -> set[str]:
    return {c.entity_path for c in rdf.load_recording(str(path)).schema().component_columns()}


def frames_of(path: Path, entity: str) -> int:
    """Rows on the frame timeline that hold data for `entity`."""
    view = rdf.load_recording(str(path)).view(index="frame", contents=f"/{entity}")
    return view.select().read_all().num_rows


def episode_length(dataset_root: Path, episode: int) -> int:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return int(LeRobotDataset("local/d", root=dataset_root).meta.episodes[episode]["length"])


@pytest.mark.slow
def test_a_dataset_episode_is_recorded_frame_by_frame(push_demos, tmp_path):
    out = tmp_path / "replay.rrd"
    result = replay("--dataset.root", push_demos.out, "--episode", "3", "--out", out)
    assert result.returncode == 0, result.stderr[-2000:]
    assert {f"/episode_3/{e}" for e in SCENE + PLOTS} <= entities(out)
    assert frames_of(out, "episode_3/scene/gripper") == episode_length(push_demos.out, 3)
    assert "rerun " in result.stdout and not list(tmp_path.glob(".*partial*"))


@pytest.mark.slow
def test_episode_lists_and_all(push_demos, tmp_path):
    assert parse_episodes(["1", "4"], 6) == [1, 4] and parse_episodes(["1,4,5"], 6) == [1, 4, 5]
    assert parse_episodes(["all"], 6) == list(range(6))
    out = tmp_path / "all.rrd"
    assert replay("--dataset.root", push_demos.out, "--episode", "all", "--out", out).returncode == 0
    assert {f"/episode_{i}/scene/gripper" for i in range(6)} <= entities(out)


@pytest.mark.slow
def test_the_camera_stream_is_recorded_when_the_dataset_has_one(tmp_path):
    from vins_lerobot.data.demos import DemoConfig, make_demos

    root = tmp_path / "fetch_reach_video"
    make_demos(DemoConfig(task="reach", n=1, seed=5, out=root, video=True), progress=False)
    out = tmp_path / "video.rrd"
    result = replay("--dataset.root", root, "--episode", "0", "--out", out)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "/episode_0/camera/front" in entities(out) and "/episode_0/scene/object" not in entities(out)
    assert frames_of(out, "episode_0/camera/front") == episode_length(root, 0)


@pytest.mark.slow
def test_a_vins_rollout_records_its_search_and_value_maps(trained_checkpoints, tmp_path):
    out = tmp_path / "rollout.rrd"
    result = replay("--policy.path", trained_checkpoints["vins"], "--env", "push", "--seed", "123", "--out", out,
                    "--value_map", "--value_map_every", "20", "--value_map_size", "8")
    assert result.returncode == 0, result.stderr[-2000:]
    prefix = "/rollout_seed_123"
    names = entities(out)
    assert {f"{prefix}/{e}" for e in SCENE + PLOTS} <= names
    assert {f"{prefix}/vins/value", f"{prefix}/scene/candidates", f"{prefix}/scene/chosen", f"{prefix}/value_map"} <= names
    assert frames_of(out, "rollout_seed_123/scene/gripper") == 50  # Fetch episodes are 50 steps
    assert frames_of(out, "rollout_seed_123/value_map") == 3  # steps 0, 20, 40
    pngs = sorted(tmp_path.glob("rollout_rollout_seed_123_t*.png"))
    assert [p.name[-8:] for p in pngs] == ["t000.png", "t020.png", "t040.png"]


@pytest.mark.slow
def test_a_bc_rollout_records_without_the_search(trained_checkpoints, tmp_path):
    out = tmp_path / "bc.rrd"
    assert replay("--policy.path", trained_checkpoints["bc"], "--env", "push", "--seed", "5", "--out", out).returncode == 0
    names = entities(out)
    assert "/rollout_seed_5/scene/gripper" in names and "/rollout_seed_5/vins/value" not in names


def test_the_value_map_grid_equals_v_evaluated_directly(trained_checkpoints, push_demos):
    policy, pre, _ = load_policy(trained_checkpoints["vins"])
    task = get_task("push")
    obs, _ = make_env(task).reset(seed=11)
    state, goal = obs["observation"], obs["desired_goal"]
    frames = observation_frames(task, obs)
    m = value_map(policy, pre, task, frames, size=7)
    assert m.values.shape == (7, 7) and m.xs.shape == (7,) and m.ys.shape == (7,)
    for i, j in [(0, 0), (3, 5), (6, 2)]:
        s = state.astype(np.float32).copy()
        s[0], s[1] = m.xs[j], m.ys[i]
        s[OBJECT_REL_POS] = s[OBJECT_POS] - s[GRIP_POS]
        direct = values_of(policy, pre, {OBS_STATE: s[None], OBS_GOAL: goal[None].astype(np.float32)})[0]
        assert np.isclose(m.values[i, j], direct, atol=1e-5), (i, j, m.values[i, j], direct)
    # Only the gripper x-y (and the relative position, recomputed from it) change across the grid.
    states = grid_states(task, frames, m.xs, m.ys)[OBS_STATE]
    untouched = [d for d in range(task.state_dim) if d not in (0, 1, 6, 7, 8)]  # 6-8: recomputed
    assert np.array_equal(states[:, untouched], np.repeat(state[None, untouched].astype(np.float32), 49, axis=0))


@pytest.mark.slow
def test_with_and_without_negative_sampling_side_by_side(trained_checkpoints, push_demos, tmp_path):
    no_ns = train(small_train_config("vins", push_demos.out, tmp_path / "no_ns", steps=50, negative_sampling=False),
                  progress=False).output_dir / "checkpoints/last/pretrained_model"
    out = tmp_path / "vs.rrd"
    result = replay("--policy.path", trained_checkpoints["vins"], "--value_map_vs", no_ns, "--env", "push",
                    "--seed", "3", "--out", out, "--value_map_every", "100", "--value_map_size", "6")
    assert result.returncode == 0, result.stderr[-2000:]
    png = tmp_path / "vs_rollout_seed_3_t000.png"
    assert png.is_file()
    from PIL import Image

    width, height = Image.open(png).size
    assert width > 1.6 * height  # two panels side by side


@pytest.mark.slow
@pytest.mark.parametrize("case", ["episode_out_of_range", "not_a_dataset", "bc_value_map", "out_exists",
                                  "nothing_to_replay", "wrong_env"])
def test_bad_input_exits_2_before_any_work(case, push_demos, trained_checkpoints, tmp_path):
    out = tmp_path / "r.rrd"
    args = {
        "episode_out_of_range": (["--dataset.root", push_demos.out, "--episode", "6"], "out of range"),
        "not_a_dataset": (["--dataset.root", tmp_path, "--episode", "0"], "is not a LeRobot dataset"),
        "bc_value_map": (["--policy.path", trained_checkpoints["bc"], "--env", "push", "--value_map"],
                         "needs a policy with a value function"),
        "out_exists": (["--dataset.root", push_demos.out, "--episode", "0"], "pass --overwrite"),
        "nothing_to_replay": ([], "nothing to replay"),
        "wrong_env": (["--policy.path", trained_checkpoints["vins"], "--env", "reach"], "another task"),
    }[case]
    if case == "out_exists":
        out.write_bytes(b"keep me")
    result = replay(*args[0], "--out", out)
    assert result.returncode == 2, result.stderr[-2000:]
    last = result.stderr.strip().splitlines()[-1]
    assert args[1] in last, last
    if case == "out_exists":
        assert out.read_bytes() == b"keep me"
    else:
        assert not out.exists()
    with pytest.raises(ReplayError):
        parse_episodes(["x"], 3)


@pytest.mark.slow
def test_with_its_dataset_gone_a_checkpoint_s_own_record_names_the_task_as_for_evaluate(trained_checkpoints, tmp_path):
    import json
    import shutil

    from vins_lerobot.checkpoints import trained_env

    moved = tmp_path / "pretrained_model"
    shutil.copytree(trained_checkpoints["bc"], moved)
    train_config = json.loads((moved / "train_config.json").read_text())
    train_config["dataset"]["root"] = str(tmp_path / "gone")
    (moved / "train_config.json").write_text(json.dumps(train_config))
    assert trained_env(moved) == ("FetchPush-v4", "its train_config.json")
    out = tmp_path / "bc.rrd"
    result = replay("--policy.path", moved, "--seed", "5", "--out", out)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "/rollout_seed_5/scene/gripper" in entities(out)
