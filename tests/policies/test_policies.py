"""Every policy type trains through each entry point, saves, reloads and acts identically."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from lerobot.policies.factory import get_policy_class

from vins_lerobot.checkpoints import load_policy
from vins_lerobot.data.features import observation_batch
from vins_lerobot.envs.fetch import get_task, make_env
from vins_lerobot.training.in_memory import train

ROOT = Path(__file__).resolve().parents[2]
POLICY_TYPES = ["bc", "vins", "iql"]  # iql: the offline-RL peer (torchrl's IQL)


def env_observations(n=4):
    env = make_env("push")
    obs = [env.reset(seed=100 + i)[0] for i in range(n)]
    for _ in range(5):  # a few off-reset states too
        obs.append(env.step(env.action_space.sample())[0])
    return observation_batch(get_task("push"), obs)


def act(policy, preprocessor, postprocessor, batch):
    policy.reset()
    return postprocessor(policy.select_action(preprocessor(dict(batch))))


def checkpoint(output_dir: Path) -> Path:
    return output_dir / "checkpoints" / "last" / "pretrained_model"


@pytest.mark.parametrize("policy_type", POLICY_TYPES)
def test_trained_policy_acts_identically_after_reload(policy_type, push_demos, train_config, tmp_path):
    result = train(train_config(policy_type, push_demos.out, tmp_path / "run"), progress=False)
    batch = env_observations()
    before = act(result.policy, result.preprocessor, result.postprocessor, batch)
    after = act(*load_policy(checkpoint(result.output_dir)), batch)
    assert before.shape == (9, 4)
    assert torch.equal(before, after)
    assert before.abs().max() <= 1.0
    files = {p.name for p in checkpoint(result.output_dir).iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
            "policy_postprocessor.json"} <= files


@pytest.mark.slow
@pytest.mark.parametrize("policy_type", POLICY_TYPES)
@pytest.mark.parametrize("entry_point", ["lerobot-train", "pipelines/train.py"])
def test_cli_entry_points_train_checkpoints_that_load(policy_type, entry_point, push_demos, tmp_path):
    out = tmp_path / "run"
    if entry_point == "lerobot-train":
        command = [str(Path(sys.executable).with_name("lerobot-train"))]
    else:
        command = [sys.executable, str(ROOT / "pipelines" / "train.py")]
    flags = [f"--policy.type={policy_type}", f"--dataset.repo_id=local/{push_demos.out.name}",
             f"--dataset.root={push_demos.out}", f"--output_dir={out}", "--steps=4", "--batch_size=8",
             "--save_freq=2", "--num_workers=0", "--eval_freq=0", "--wandb.enable=false", "--policy.hidden_dim=32"]
    result = subprocess.run(command + flags, capture_output=True, text=True, cwd=tmp_path, timeout=600,
                            env={**__import__("os").environ, "HF_HUB_OFFLINE": "1"})
    assert result.returncode == 0, result.stderr[-3000:]
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["000002", "000004", "last"]
    policy, pre, post = load_policy(checkpoint(out))
    assert policy.name == policy_type and not policy.config.push_to_hub
    batch = env_observations()
    first = act(policy, pre, post, batch)
    assert first.shape == (9, 4) and first.abs().max() <= 1.0
    assert torch.equal(first, act(*load_policy(checkpoint(out)), batch))


def test_seeded_cpu_training_is_deterministic(push_demos, train_config, tmp_path):
    a = train(train_config("vins", push_demos.out, tmp_path / "a"), progress=False).policy.state_dict()
    b = train(train_config("vins", push_demos.out, tmp_path / "b"), progress=False).policy.state_dict()
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_checkpoint_of_another_type_is_refused(push_demos, train_config, tmp_path):
    result = train(train_config("bc", push_demos.out, tmp_path / "bc", steps=2), progress=False)
    with pytest.raises(ValueError, match="another policy type"):
        get_policy_class("vins").from_pretrained(checkpoint(result.output_dir))


def test_vins_without_reward_columns_counts_the_last_frame_as_success(tmp_path, train_config):
    """A dataset with states, goals and actions only: the paper's reward from each episode's last frame as its
    success; the dataset's own reward (absent) is refused with one line naming the column."""
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vins_lerobot.data.features import ACTION, OBS_GOAL, OBS_STATE, demo_features
    from vins_lerobot.envs.fetch import get_task

    features = {k: v for k, v in demo_features(get_task("push")).items() if k in (OBS_STATE, OBS_GOAL, ACTION)}
    ds = LeRobotDataset.create("local/no_reward", 25, features, root=tmp_path / "no_reward", use_videos=False)
    for t in range(10):
        ds.add_frame({OBS_STATE: np.zeros(25, np.float32), OBS_GOAL: np.zeros(3, np.float32),
                      ACTION: np.zeros(4, np.float32), "task": "x"})
    ds.save_episode()
    ds.finalize()
    result = train(train_config("vins", tmp_path / "no_reward", tmp_path / "run", steps=2), progress=False)
    demos = result.policy.demos
    assert demos.reward.tolist() == [-1.0] * 9 + [0.0] and demos.mc_return[0] == -9.0
    assert result.policy.config.horizon == 10 and result.policy.config.v_min == -10.0
    with pytest.raises(ValueError, match="--policy.reward=dataset reads next.reward"):
        train(train_config("vins", tmp_path / "no_reward", tmp_path / "run2", steps=2, reward="dataset"),
              progress=False)


@pytest.mark.parametrize("policy_type", ["bc", "vins"])
def test_one_unbatched_dataset_observation_goes_through_the_policys_own_preprocessor(trained_checkpoints, push_demos,
                                                                                      policy_type):
    # LeRobot's robot loops pass one observation: every key the policy reads must get its batch dim.
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    policy, pre, post = load_policy(trained_checkpoints[policy_type])
    frame = LeRobotDataset(f"local/{push_demos.out.name}", root=push_demos.out)[7]
    obs = {k: v for k, v in frame.items() if k.startswith("observation.")}
    assert obs["observation.environment_state"].dim() == 1
    policy.reset()
    action = post(policy.select_action(pre(obs)))
    assert action.shape == (1, 4)


def test_select_action_runs_on_one_thread_and_leaves_the_callers_setting(trained_checkpoints):
    policy, pre, post = load_policy(trained_checkpoints["vins"])
    batch = pre(dict(env_observations()))
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        seen = []
        original = policy.score_candidates
        policy.score_candidates = lambda *a: seen.append(torch.get_num_threads()) or original(*a)
        policy.reset()
        action = policy.select_action(batch)
        assert seen == [1] and torch.get_num_threads() == 2
        policy.score_candidates = original
        policy.reset()
        torch.set_num_threads(1)  # the wrapper changes only the thread count (2 threads may round differently)
        assert torch.equal(action, type(policy).select_action.__wrapped__(policy, batch))
    finally:
        torch.set_num_threads(before)


def test_iql_is_deterministic_on_the_cpu_and_refuses_bad_options(push_demos, train_config, tmp_path):
    from vins_lerobot.policies.iql.configuration_iql import IqlConfig

    a = train(train_config("iql", push_demos.out, tmp_path / "a", steps=20), progress=False)
    b = train(train_config("iql", push_demos.out, tmp_path / "b", steps=20), progress=False)
    sa, sb = a.policy.state_dict(), b.policy.state_dict()
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    assert {"loss_actor", "loss_qvalue", "loss_value"} <= set(a.last_logs)
    # policy.update() (called after each optimizer step) moves the target Qs toward the online ones by tau.
    iql = a.policy.iql
    online = iql.qvalue_network_params.flatten_keys().clone()
    target = iql.target_qvalue_network_params.flatten_keys().clone()
    a.policy.update()
    moved = iql.target_qvalue_network_params.flatten_keys()
    tau = a.policy.config.target_tau
    assert all(torch.allclose(moved[k], (1 - tau) * target[k] + tau * online[k], atol=1e-6) for k in online.keys())
    assert any(not torch.equal(moved[k], target[k]) for k in online.keys())
    for bad, words in (({"expectile": 1.0}, "expectile"), ({"target_tau": 0.0}, "target_tau")):
        with pytest.raises(ValueError, match=words):
            IqlConfig(**bad)


def test_a_goal_named_observation_goal_is_recognised_and_the_rest_is_the_state():
    from lerobot.configs.types import FeatureType, PolicyFeature

    from vins_lerobot.policies.bc.configuration_bc import BcConfig
    from vins_lerobot.policies.bc.modeling_bc import BcPolicy

    config = BcConfig(input_features={"observation.state": PolicyFeature(FeatureType.STATE, (25,)),
                                      "observation.goal": PolicyFeature(FeatureType.STATE, (3,)),
                                      "observation.environment_state": PolicyFeature(FeatureType.ENV, (6,))},
                      output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))})
    policy = BcPolicy(config)
    assert config.goal_key == "observation.goal"
    assert config.state_keys == ["observation.state", "observation.environment_state"] and config.state_dim == 31
    assert policy.actor.net[0].in_features == 31 + 3


@pytest.mark.parametrize("policy_type, field", [("vins", "alpha"), ("vins", "ns_lambda"), ("vins", "tau"),
                                                ("bc", "lr"), ("iql", "lr")])
@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_non_finite_float_option_is_refused_by_name(policy_type, field, value):
    from lerobot.configs.policies import PreTrainedConfig

    import vins_lerobot.policies  # noqa: F401

    with pytest.raises(ValueError, match=f"^{field} must be a finite number, got {value}$"):
        PreTrainedConfig.get_choice_class(policy_type)(**{field: value})


def test_an_older_checkpoint_holding_retired_fields_loads_unchanged_and_acts_the_same(trained_checkpoints, tmp_path):
    import json
    import shutil

    from vins_lerobot.checkpoints import CheckpointError, check_checkpoint

    today = trained_checkpoints["vins"]
    old = tmp_path / "old"
    shutil.copytree(today, old)
    config = json.loads((old / "config.json").read_text())
    state_keys = config.pop("state_keys")
    assert len(state_keys) == 1
    written = {**config, "state_keys": None, "state_key": state_keys[0], "candidate_seed": 0, "value_layer_norm": True}
    (old / "config.json").write_text(json.dumps(written))
    batch = env_observations()
    assert torch.equal(act(*load_policy(today), batch), act(*load_policy(old), batch))
    assert json.loads((old / "config.json").read_text()) == written  # read, never rewritten
    (old / "config.json").write_text(json.dumps({**written, "value_layer_norm": False}))
    with pytest.raises(CheckpointError, match="value_layer_norm=False is no option any more"):
        check_checkpoint(old)


def test_a_vins_config_is_resolved_from_the_dataset_before_its_networks_are_built(push_demos, train_config, tmp_path):
    import dataclasses

    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    meta = LeRobotDatasetMetadata(f"local/{push_demos.out.name}", root=push_demos.out)
    built = make_policy(train_config("vins", push_demos.out, tmp_path).policy, ds_meta=meta).config
    resolved = train_config("vins", push_demos.out, tmp_path).policy
    resolved.input_features, resolved.output_features = built.input_features, built.output_features
    resolved.resolve_inputs(meta)
    assert dataclasses.asdict(resolved) == dataclasses.asdict(built)  # building the policy wrote nothing more
    assert resolved.horizon == max(meta.episodes["length"]) and resolved.reward_range == [-1.0, 0.0]
