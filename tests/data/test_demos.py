"""The demonstration stage: datasets made by make_demos load with stock LeRobot and hold what they say."""

import hashlib
import json

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from vins_lerobot.data.demos import PROVENANCE_KEY, DemoConfig, ExpertFailedError, dataset_seeds, make_demos
from vins_lerobot.data.features import (
    ACTION,
    DONE,
    EXECUTED_ACTION,
    OBS_ACHIEVED_GOAL,
    OBS_GOAL,
    OBS_STATE,
    REWARD,
    SUCCESS,
    demo_features,
)
from vins_lerobot.envs.fetch import FPS, get_task


def load(root):
    return LeRobotDataset(f"local/{root.name}", root=root)


def parquet_hash(root) -> str:
    return hashlib.sha256((root / "data/chunk-000/file-000.parquet").read_bytes()).hexdigest()


@pytest.mark.slow
def test_loads_with_stock_lerobot_offline(push_demos):
    ds = load(push_demos.out)
    task = get_task("push")
    assert ds.num_episodes == 6 and ds.meta.total_episodes == 6
    assert ds.num_frames == push_demos.frames == 6 * 50
    assert ds.fps == FPS == 25
    features = ds.meta.features
    for key, spec in demo_features(task).items():
        assert features[key]["dtype"] == spec["dtype"]
        assert tuple(features[key]["shape"]) == spec["shape"]
        assert features[key]["names"] == spec["names"]
    assert features[OBS_STATE]["names"][:3] == ["grip_pos_x", "grip_pos_y", "grip_pos_z"]
    item = ds[0]
    assert item[OBS_STATE].dtype == torch.float32 and item[OBS_STATE].shape == (25,)
    assert item[OBS_GOAL].shape == (3,) and item[OBS_ACHIEVED_GOAL].shape == (3,)
    assert item[ACTION].shape == (4,) and item[ACTION].abs().max() <= 1
    assert item[DONE].dtype == torch.bool and item[SUCCESS].dtype == torch.bool
    assert item["task"] == task.instruction


def test_every_kept_episode_ends_in_success(push_demos):
    table = load(push_demos.out).hf_dataset.with_format("numpy")[:]
    episode = table["episode_index"]
    last = np.r_[episode[1:] != episode[:-1], True]
    assert table[SUCCESS][last].all()
    assert table[DONE][last].all() and not table[DONE][~last].any()
    # The env's sparse reward: 0 exactly when the step ended in success.
    np.testing.assert_array_equal(table[REWARD] == 0, table[SUCCESS])
    np.testing.assert_array_equal(table["frame_index"][last], 49)


def test_next_state_pairs_are_consistent(push_demos):
    ds = LeRobotDataset(f"local/{push_demos.out.name}", root=push_demos.out,
                        delta_timestamps={OBS_STATE: [0, 1 / FPS]})
    plain = load(push_demos.out)
    for idx in [0, 1, 48, 49, 50, 123, 299]:
        pair = ds[idx]
        assert pair[OBS_STATE].shape == (2, 25)
        np.testing.assert_array_equal(pair[OBS_STATE][0], plain[idx][OBS_STATE])
        if plain[idx]["frame_index"] < 49:
            assert not pair[f"{OBS_STATE}_is_pad"][1]
            np.testing.assert_array_equal(pair[OBS_STATE][1], plain[idx + 1][OBS_STATE])
        else:
            assert pair[f"{OBS_STATE}_is_pad"][1]


def test_provenance_records_seeds_and_versions(push_demos):
    info = json.loads((push_demos.out / "meta/info.json").read_text())
    record = info[PROVENANCE_KEY]
    assert record["env_id"] == "FetchPush-v4"
    assert record["expert"]["name"] == "push_phased" and record["expert"]["version"]
    assert record["config"]["seed"] == 3 and record["config"]["noise"] == 0.0
    assert record["package_versions"]["lerobot"] == "0.4.4"
    assert len(record["episode_seeds"]) == 6 == len(set(record["episode_seeds"]))
    assert dataset_seeds(push_demos.out) >= set(record["episode_seeds"])


def test_same_seed_same_data_other_seed_other_states(push_demos, tmp_path):
    again = make_demos(DemoConfig(task="push", n=6, seed=3, out=tmp_path / "again"), progress=False)
    assert parquet_hash(again.out) == parquet_hash(push_demos.out)
    other = make_demos(DemoConfig(task="push", n=2, seed=4, out=tmp_path / "other"), progress=False)
    first = lambda root: load(root).hf_dataset.with_format("numpy")[0][OBS_STATE]  # noqa: E731
    assert not np.allclose(first(other.out), first(push_demos.out))
    assert not set(other.episode_seeds) & set(push_demos.episode_seeds)


def test_bulk_writer_writes_what_stock_save_episode_writes(tmp_path):
    """The bulk path must produce the same parquet tables as LeRobot's add_frame/save_episode."""
    import pyarrow.parquet as pq

    from vins_lerobot.data.rollout import rollout
    from vins_lerobot.data.writer import EpisodeWriter
    from vins_lerobot.envs.fetch import make_env
    from vins_lerobot.experts import make_expert

    task = get_task("pick")
    env, expert = make_env(task), make_expert("pick")
    episodes = [rollout(env, task, expert, s, 0.1, np.random.default_rng(s)) for s in range(3)]
    features = demo_features(task)
    bulk = EpisodeWriter(tmp_path / "bulk", "local/bulk", features, FPS, task.instruction, flush_every=2,
                         robot_type=task.robot_type)
    for e in episodes:
        bulk.add(e)
    bulk.commit()
    stock = LeRobotDataset.create("local/stock", FPS, features, root=tmp_path / "stock", use_videos=False,
                                  robot_type=task.robot_type)
    for e in episodes:
        for t in range(e.length):
            stock.add_frame({**{k: v[t] for k, v in e.frames.items()}, "task": task.instruction})
        stock.save_episode()
    stock.finalize()
    for rel in ["data/chunk-000/file-000.parquet", "meta/episodes/chunk-000/file-000.parquet",
                "meta/tasks.parquet"]:
        assert pq.read_table(tmp_path / "bulk" / rel).equals(pq.read_table(tmp_path / "stock" / rel)), rel
    info = lambda name: json.loads((tmp_path / name / "meta/info.json").read_text())  # noqa: E731
    assert info("bulk") == info("stock")
    stats = lambda name: json.loads((tmp_path / name / "meta/stats.json").read_text())  # noqa: E731
    for key, per_stat in stats("stock").items():
        for stat, value in per_stat.items():
            np.testing.assert_allclose(stats("bulk")[key][stat], value, rtol=1e-6, err_msg=f"{key}/{stat}")


def test_noise_perturbs_execution_not_labels(tmp_path):
    report = make_demos(DemoConfig(task="reach", n=3, seed=0, noise=0.3, out=tmp_path / "noisy"), progress=False)
    table = load(report.out).hf_dataset.with_format("numpy")[:]
    executed, label = table[EXECUTED_ACTION], table[ACTION]
    assert np.abs(executed - label)[:, :3].mean() > 0.05
    assert np.abs(label).max() <= 1 and np.abs(executed).max() <= 1


def test_keep_failures_keeps_failed_episodes(tmp_path):
    report = make_demos(DemoConfig(task="push", n=4, noise=3.0, keep_failures=True, out=tmp_path / "all"),
                        progress=False)
    assert report.episodes == report.attempts == 4
    assert report.successes < 4
    assert load(report.out).num_episodes == 4


def test_failing_expert_stops_within_budget_and_writes_nothing(tmp_path):
    out = tmp_path / "hopeless"
    with pytest.raises(ExpertFailedError, match="Lower --noise"):
        make_demos(DemoConfig(task="push", n=5, noise=5.0, out=out), progress=False)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("remove", ["meta/stats.json", "meta/tasks.parquet", "data/chunk-000/file-000.parquet",
                                    "meta/episodes/chunk-000/file-000.parquet"])
def test_an_incomplete_dataset_is_named_before_lerobot_looks_on_the_hub(push_demos, tmp_path, remove):
    import shutil

    from vins_lerobot.data.check import IncompleteDatasetError, require_complete_dataset

    copy = tmp_path / "d"
    shutil.copytree(push_demos.out, copy)
    assert require_complete_dataset(copy) == copy
    (copy / remove).unlink()
    with pytest.raises(IncompleteDatasetError) as error:
        require_complete_dataset(copy)
    assert f"is not a complete LeRobot dataset ({remove} is missing" in str(error.value)
