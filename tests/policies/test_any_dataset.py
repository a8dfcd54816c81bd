"""The policies on LeRobot state datasets that pipelines/make_demos.py did not write: generic names, no goal or a
goal under another key, a dense reward, actions outside [-1, 1]; and the datasets they still refuse."""

import math

import numpy as np
import pytest
import torch

from vins_lerobot.eval.learning_curve import dataset_validation
from vins_lerobot.training.in_memory import train

EPISODES, FRAMES, SPEED = 8, 30, 0.05


def write_dataset(root, goal_key: str | None = "observation.goal", names="list", dense_reward: str = "negative",
                  action_scale: float = 3.0, frames: int = FRAMES, success: bool = True):
    """A point mass driven to a goal by a proportional expert, written with LeRobot's own API as a user would:
    observation.state (x, y), an optional goal, an action in [-action_scale, action_scale], the env's next.reward,
    next.success and next.done."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    state_names = {"list": ["s0", "s1"], "dict": {"axes": ["x", "y"]}, "none": None}[names]
    features = {"observation.state": {"dtype": "float32", "shape": (2,), "names": state_names},
                "action": {"dtype": "float32", "shape": (2,), "names": None},
                "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
                "next.done": {"dtype": "bool", "shape": (1,), "names": None}}
    if success:
        features["next.success"] = {"dtype": "bool", "shape": (1,), "names": None}
    if goal_key:
        features[goal_key] = {"dtype": "float32", "shape": (2,), "names": ["gx", "gy"]}
    ds = LeRobotDataset.create("user/point_mass", 10, features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for _ in range(EPISODES):
        x, g = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2) if goal_key else np.zeros(2)
        for t in range(frames):
            a = np.clip(action_scale * (g - x), -action_scale, action_scale)
            x = x + SPEED * a / action_scale * 3
            dist = float(np.linalg.norm(x - g))
            reward = -dist if dense_reward == "negative" else 1.0 - dist
            frame = {"observation.state": x.astype(np.float32), "action": a.astype(np.float32),
                     "next.reward": np.array([reward], np.float32), "next.done": np.array([t == frames - 1]),
                     "task": "reach the goal"}
            if success:
                frame["next.success"] = np.array([dist < 0.05])
            if goal_key:
                frame[goal_key] = g.astype(np.float32)
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    return root


def config(policy_type, root, out, steps=60, **fields):
    from tests.conftest import small_train_config

    return small_train_config(policy_type, root, out, steps=steps, **fields)


def act_unbatched(result, observation: dict) -> np.ndarray:
    """One unbatched observation through the checkpoint's own LeRobot processors, as a robot loop passes it."""
    from vins_lerobot.checkpoints import load_policy

    policy, pre, post = load_policy(result.output_dir / "checkpoints" / "last" / "pretrained_model")
    batch = pre({k: torch.as_tensor(v) for k, v in observation.items()})
    return post(policy.select_action(batch)).numpy()


@pytest.mark.slow
@pytest.mark.parametrize("policy_type", ["bc", "vins", "iql"])
def test_a_goal_conditioned_user_dataset_trains_with_no_policy_flags_and_acts_unbatched(tmp_path, policy_type):
    root = write_dataset(tmp_path / "ds")
    result = train(config(policy_type, root, tmp_path / "run"), progress=False)
    c = result.policy.config
    assert c.state_keys == ["observation.state"] and c.goal_key == "observation.goal"  # recognised by its name
    assert c.state_names == ["s0", "s1"] and c.action_names == ["action[0]", "action[1]"]
    assert c.action_normalization == "MIN_MAX"
    action = act_unbatched(result, {"observation.state": np.zeros(2, np.float32),
                                    "observation.goal": np.ones(2, np.float32)})
    assert action.shape == (1, 2) and np.isfinite(action).all()
    if policy_type == "vins":
        assert c.horizon == FRAMES and c.reward == "success" and (c.v_min, c.v_max) == (-FRAMES, 0.0)
        assert c.value_state_names is None and result.policy.perturb_indices.tolist() == [0, 1]  # every state dim


@pytest.mark.slow
def test_a_dataset_without_a_goal_and_without_names(tmp_path):
    root = write_dataset(tmp_path / "ds", goal_key=None, names="none")
    for policy_type in ("bc", "vins"):
        result = train(config(policy_type, root, tmp_path / policy_type), progress=False)
        c = result.policy.config
        assert c.goal_key is None and c.goal_dim == 0
        assert c.state_names == ["observation.state[0]", "observation.state[1]"]
        action = act_unbatched(result, {"observation.state": np.zeros(2, np.float32)})
        assert action.shape == (1, 2) and np.isfinite(action).all()


def test_a_goal_under_another_key_and_lerobot_s_dict_names(tmp_path):
    root = write_dataset(tmp_path / "ds", goal_key="observation.target", names="dict")
    unnamed = train(config("vins", root, tmp_path / "auto"), progress=False).policy.config
    assert unnamed.goal_key is None and unnamed.state_keys == ["observation.state", "observation.target"]
    named = train(config("vins", root, tmp_path / "named", goal_key="observation.target"), progress=False)
    c = named.policy.config
    assert c.goal_key == "observation.target" and c.state_keys == ["observation.state"]
    assert c.state_names == ["x", "y"]


@pytest.mark.slow
def test_actions_outside_the_unit_box_are_normalised_not_clipped(tmp_path):
    root = write_dataset(tmp_path / "ds", goal_key=None, action_scale=3.0)
    result = train(config("bc", root, tmp_path / "run", steps=1500), progress=False)
    # Far from the goal (the origin) the expert commands about +-3: BC must reproduce it, not stop at 1.
    action = act_unbatched(result, {"observation.state": np.array([-0.9, -0.9], np.float32)})
    assert (action > 1.5).all(), action


@pytest.mark.slow
def test_a_dense_dataset_reward_bounds_v_by_its_own_range(tmp_path):
    root = write_dataset(tmp_path / "ds", dense_reward="positive")  # r = 1 - distance, mostly > 0
    result = train(config("vins", root, tmp_path / "run", steps=800, reward="dataset"), progress=False)
    c, demos = result.policy.config, result.policy.demos
    r_min, r_max = c.reward_range
    assert math.isclose(r_max, float(demos.reward.max())) and r_max > 0
    assert c.v_max == pytest.approx(FRAMES * r_max) and c.v_min == pytest.approx(FRAMES * min(r_min, 0.0))
    with torch.no_grad():
        v = result.policy.value(demos.state, demos.goal)
    assert c.v_min - 1 <= float(v.mean()) <= c.v_max + 1  # V learns the positive returns, inside its bounds
    assert float(v.mean()) > 0 and float((v - demos.mc_return).abs().mean()) < 0.3 * float(demos.mc_return.abs().mean())


def test_datasets_that_cannot_train_are_refused_with_one_line(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    one_frame = write_dataset(tmp_path / "one", frames=1)
    with pytest.raises(ValueError, match="one frame: VINS learns M and V from transitions"):
        train(config("vins", one_frame, tmp_path / "r1"), progress=False)
    train(config("bc", one_frame, tmp_path / "r1bc", steps=5), progress=False)  # bc trains on single frames

    no_success = write_dataset(tmp_path / "nosuccess", success=False)
    result = train(config("vins", no_success, tmp_path / "r2", steps=5), progress=False)
    assert result.policy.demos.reward.tolist()[:FRAMES] == [-1.0] * (FRAMES - 1) + [0.0]  # the last frame succeeds

    images = tmp_path / "images"
    ds = LeRobotDataset.create("user/images", 10, {
        "observation.images.front": {"dtype": "image", "shape": (8, 8, 3), "names": ["height", "width", "channels"]},
        "action": {"dtype": "float32", "shape": (2,), "names": None}}, root=images, use_videos=False)
    for _ in range(3):
        ds.add_frame({"observation.images.front": np.zeros((8, 8, 3), np.uint8), "action": np.zeros(2, np.float32),
                      "task": "x"})
    ds.save_episode()
    ds.finalize()
    with pytest.raises(ValueError, match="reads a state .* and the dataset has none"):
        train(config("bc", images, tmp_path / "r3"), progress=False)


@pytest.mark.slow
@pytest.mark.parametrize(("entry_point", "policy_type"), [("lerobot-train", "bc"), ("lerobot-train", "vins"),
                                                          ("lerobot-train", "iql"), ("pipelines/train.py", "vins")])
def test_both_trainers_take_a_user_dataset_with_no_policy_flags(tmp_path, policy_type, entry_point):
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = write_dataset(tmp_path / "ds")
    out = tmp_path / "run"
    command = ([str(Path(sys.executable).with_name("lerobot-train"))] if entry_point == "lerobot-train"
               else [sys.executable, str(Path(__file__).resolve().parents[2] / "pipelines" / "train.py")])
    flags = [f"--policy.type={policy_type}", "--dataset.repo_id=user/point_mass", f"--dataset.root={root}",
             f"--output_dir={out}", "--steps=4", "--batch_size=16", "--save_freq=4", "--num_workers=0",
             "--eval_freq=0", "--wandb.enable=false"]
    run = subprocess.run(command + flags, capture_output=True, text=True, cwd=tmp_path, timeout=600,
                         env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert run.returncode == 0, run.stderr[-3000:]
    from vins_lerobot.checkpoints import load_policy

    policy, pre, post = load_policy(out / "checkpoints" / "last" / "pretrained_model")
    assert policy.config.goal_key == "observation.goal" and policy.config.state_names == ["s0", "s1"]
    batch = pre({"observation.state": torch.zeros(2), "observation.goal": torch.ones(2)})
    assert post(policy.select_action(batch)).shape == (1, 2)


@pytest.mark.slow
def test_the_policy_modules_import_only_lerobot_and_torch_of_the_project_s_stages():
    import subprocess
    import sys

    code = ("import sys\n"
            "for t in ('bc', 'vins', 'iql'):\n"
            "    for part in ('configuration', 'modeling', 'processor'):\n"
            "        __import__(f'vins_lerobot.policies.{t}.{part}_{t}')\n"
            "print(sorted(m for m in sys.modules if m.startswith('vins_lerobot.') and"
            " not m.startswith('vins_lerobot.policies')))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == "[]", run.stdout  # no env, data, training or eval module
    # The trainer rolls nothing out: validation is passed in by its caller (pipelines/train.py, the study).
    code = ("import sys, vins_lerobot.training.in_memory\n"
            "print(sorted(m for m in sys.modules if m.startswith(('vins_lerobot.eval', 'vins_lerobot.experts',"
            " 'vins_lerobot.study', 'vins_lerobot.rl'))))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and run.stdout.strip() == "[]", run.stdout + run.stderr[-2000:]


def test_a_dataset_of_unknown_origin_trains_to_steps_with_a_note_that_no_validation_env_is_known(tmp_path, caplog):
    import logging

    root = write_dataset(tmp_path / "ds")
    cfg = config("vins", root, tmp_path / "run", steps=6)
    cfg.eval_freq = 3  # pipelines/train.py's default asks for validation; this dataset names no env
    with caplog.at_level(logging.INFO):
        result = train(cfg, progress=False, validation=dataset_validation(root))
    assert result.steps == 6 and result.best_step is None
    assert any("no validation env is known" in r.getMessage() for r in caplog.records)
    assert (tmp_path / "run" / "checkpoints" / "last").exists()


def test_a_run_that_fails_or_is_interrupted_before_writing_leaves_no_output_folder(tmp_path, monkeypatch):
    one_frame = write_dataset(tmp_path / "one", frames=1)
    with pytest.raises(ValueError, match="one frame"):
        train(config("vins", one_frame, tmp_path / "failed"), progress=False)
    assert not (tmp_path / "failed").exists()  # it blocked both --resume and a fresh run

    from vins_lerobot.policies.bc.modeling_bc import BcPolicy

    def interrupted(self, batch):
        raise KeyboardInterrupt

    monkeypatch.setattr(BcPolicy, "forward", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train(config("bc", write_dataset(tmp_path / "ds"), tmp_path / "interrupted"), progress=False)
    assert not (tmp_path / "interrupted").exists()
    (tmp_path / "kept").mkdir()  # a folder that was there before is left alone
    with pytest.raises(FileExistsError):
        train(config("bc", tmp_path / "ds", tmp_path / "kept"), progress=False)
    assert (tmp_path / "kept").is_dir()


def one_dim_dataset(root, state_dim: int, action_dim: int, goal: bool, action_dtype: str = "float32",
                    note: bool = False):
    """Random walks with a state, an action and, optionally, a goal of the given sizes and a text note."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {"observation.state": {"dtype": "float32", "shape": (state_dim,), "names": None},
                "action": {"dtype": action_dtype, "shape": (action_dim,), "names": None}}
    if goal:
        features["observation.goal"] = {"dtype": "float32", "shape": (2,), "names": None}
    if note:
        features["observation.note"] = {"dtype": "string", "shape": (1,), "names": None}
    ds = LeRobotDataset.create("user/small", 10, features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for _ in range(4):
        for _ in range(12):
            a = rng.normal(size=action_dim)
            frame = {"observation.state": rng.normal(size=state_dim).astype(np.float32), "task": "x",
                     "action": (a > 0) if action_dtype == "bool" else a.astype(np.float32)}
            if goal:
                frame["observation.goal"] = rng.normal(size=2).astype(np.float32)
            if note:
                frame["observation.note"] = "push it gently"
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    return root


@pytest.mark.parametrize("state_dim, action_dim, goal", [(3, 1, False), (1, 2, True), (1, 1, False)])
def test_one_dim_states_and_actions_train_and_act(tmp_path, state_dim, action_dim, goal):
    root = one_dim_dataset(tmp_path / "ds", state_dim, action_dim, goal)
    for policy_type in ("bc", "vins"):
        result = train(config(policy_type, root, tmp_path / policy_type, steps=10), progress=False)
        assert result.policy.config.state_dim == state_dim and result.policy.config.action_dim == action_dim
        observation = {"observation.state": np.zeros(state_dim, np.float32)}
        if goal:
            observation["observation.goal"] = np.zeros(2, np.float32)
        action = act_unbatched(result, observation)
        assert action.shape == (1, action_dim) and np.isfinite(action).all()


def test_a_bool_action_is_refused_in_one_line(tmp_path):
    root = one_dim_dataset(tmp_path / "ds", 3, 2, False, action_dtype="bool")
    with pytest.raises(ValueError, match="^the dataset.s action is of dtype bool; the bc policy reads and regresses numbers"):
        train(config("bc", root, tmp_path / "run"), progress=False)
    assert not (tmp_path / "run").exists()


def test_a_text_feature_beside_the_state_is_no_state(tmp_path):
    root = one_dim_dataset(tmp_path / "ds", 3, 2, False, note=True)
    for policy_type in ("bc", "vins"):
        result = train(config(policy_type, root, tmp_path / policy_type, steps=5), progress=False)
        c = result.policy.config
        assert c.state_keys == ["observation.state"] and list(c.input_features) == ["observation.state"]
        assert act_unbatched(result, {"observation.state": np.zeros(3, np.float32)}).shape == (1, 2)
