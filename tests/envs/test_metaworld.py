"""Meta-World v3 as the second task family: the env, demonstrations, training, evaluation and stock lerobot-eval."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vins_lerobot.data.demos import DemoConfig, DemoError, dataset_seeds, make_demos, validate
from vins_lerobot.data.features import OBS_GOAL, OBS_STATE
from vins_lerobot.envs.metaworld import ENVIRONMENT_STATE_NAMES, EPISODE_STEPS, STATE_NAMES
from vins_lerobot.envs.tasks import get_task, make_env


@pytest.fixture(scope="module")
def reach_demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("mw") / "metaworld_reach_2"
    return make_demos(DemoConfig(task="metaworld/reach-v3", n=2, seed=0, out=root), progress=False)


def test_a_seed_is_one_goal_and_the_goal_is_visible():
    env = make_env("metaworld/push-v3")
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=5)
    c, _ = env.reset(seed=6)
    assert np.array_equal(a, b)
    assert not np.allclose(a[36:39], c[36:39])
    assert np.allclose(c[36:39], env.env._target_pos)  # the goal is in the observation, not zeroed
    assert len(STATE_NAMES) + len(ENVIRONMENT_STATE_NAMES) == a.shape[0] == 39
    assert ENVIRONMENT_STATE_NAMES[-3:] == ["goal_x", "goal_y", "goal_z"]


def test_make_demos_writes_full_episodes_that_go_on_past_success(reach_demos):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    info = json.loads((reach_demos.out / "meta/info.json").read_text())
    assert info["robot_type"] == "metaworld" and info["fps"] == 80
    assert info["features"][OBS_STATE]["names"] == STATE_NAMES
    assert info["features"][OBS_GOAL]["names"] == ENVIRONMENT_STATE_NAMES
    assert info["vins_lerobot"]["env_id"] == "metaworld/reach-v3"
    ds = LeRobotDataset("local/metaworld_reach_2", root=reach_demos.out)
    assert reach_demos.frames == 2 * EPISODE_STEPS == ds.num_frames
    success = ds.hf_dataset["next.success"]
    first = int(np.argmax(np.asarray(success[:EPISODE_STEPS]).reshape(-1)))
    assert 0 < first < EPISODE_STEPS - 100  # reached early; the expert kept acting to step 500


def test_the_same_seed_gives_the_same_metaworld_dataset(reach_demos, tmp_path):
    import pyarrow.parquet as pq

    again = make_demos(DemoConfig(task="metaworld/reach-v3", n=2, seed=0, out=tmp_path / "again"), progress=False)
    tables = [pq.read_table(sorted((r / "data").glob("*/*.parquet"))[0]) for r in (reach_demos.out, again.out)]
    assert tables[0].equals(tables[1])


def test_unknown_metaworld_task_is_refused_before_any_work(tmp_path):
    with pytest.raises(DemoError, match="unknown Meta-World task 'metaworld/pushh-v3'"):
        validate(DemoConfig(task="metaworld/pushh-v3", n=2, out=tmp_path / "x"))
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_bc_and_vins_train_on_metaworld_and_evaluate_on_fresh_goals(reach_demos, tmp_path, train_config):
    from vins_lerobot.checkpoints import load_policy
    from vins_lerobot.eval.evaluate import EvalError, EvalRequest, evaluate, resolve
    from vins_lerobot.eval.perturb import Perturbation
    from vins_lerobot.training.in_memory import train

    for policy_type in ("bc", "vins"):
        result = train(train_config(policy_type, reach_demos.out, tmp_path / policy_type, steps=20), progress=False)
        checkpoint = result.output_dir / "checkpoints" / "last" / "pretrained_model"
        policy, _, _ = load_policy(checkpoint, {})
        c = policy.config
        assert c.state_keys == [OBS_STATE, OBS_GOAL] and c.goal_key is None  # the Meta-World preset
        if policy_type == "vins":
            assert c.horizon == EPISODE_STEPS and c.v_min < -EPISODE_STEPS / 2
            assert "goal_x" in c.value_state_names and c.perturb_state_names == ["hand_x", "hand_y", "hand_z"]
            assert c.n_candidates == 50  # the preset keeps the search under the simulator step
        summary = evaluate(EvalRequest(checkpoint, n_episodes=2, workers=1, out_dir=tmp_path / f"eval_{policy_type}"),
                           progress=False)
        assert summary["env_id"] == "metaworld/reach-v3" and summary["n_episodes"] == 2
        seeds = [json.loads(line)["seed"] for line in (tmp_path / f"eval_{policy_type}/records.jsonl").open()]
        assert not set(seeds) & dataset_seeds(reach_demos.out)
    with pytest.raises(EvalError, match="has no object to displace"):
        resolve(EvalRequest(checkpoint, perturbation=Perturbation("object", 0.05)))
    with pytest.raises(EvalError, match="outside the 500-step episode"):
        resolve(EvalRequest(checkpoint, perturbation=Perturbation("gripper", 0.1, step=498)))
    pushed = evaluate(EvalRequest(checkpoint, n_episodes=2, workers=1, perturbation=Perturbation("gripper", 0.1)),
                      progress=False)
    assert pushed["perturbation"]["kind"] == "gripper" and pushed["n_episodes"] == 2
    oracle = evaluate(EvalRequest(checkpoint, n_episodes=1, workers=1, oracle=True, overrides={"n_candidates": 3}),
                      progress=False)
    assert oracle["oracle_model"] and oracle["n_episodes"] == 1
    with pytest.raises(EvalError, match="another task"):
        resolve(EvalRequest(checkpoint, task="push"))  # a 4-dim Meta-World state against Fetch's 25


@pytest.mark.parametrize("name", ["push-v3", "pick-place-v3", "peg-insert-side-v3"])
def test_the_object_perturbation_moves_a_metaworld_object_the_distance_asked_and_stops_it(name):
    from vins_lerobot.eval.perturb import Perturbation, directions, displace_objects

    task, env = get_task(f"metaworld/{name}"), make_env(f"metaworld/{name}")
    obs = env.reset(seed=3)[0]
    dirs = directions([3])
    moved = displace_objects(Perturbation("object", 0.05, step=0), 0, [env], [obs], dirs, task)[0]
    np.testing.assert_allclose(moved[4:6] - obs[4:6], 0.05 * dirs[0], atol=1e-6)  # the observation shows it
    after = env.step(np.zeros(4))[0]
    assert np.linalg.norm(after[4:6] - moved[4:6]) < 0.005  # stopped where it was put
    env.close()


def test_the_oracle_simulates_each_metaworld_candidate_as_env_step_does_and_leaves_the_env_as_it_was():
    task, env, twin = get_task("metaworld/pick-place-v3"), make_env("metaworld/pick-place-v3"), None
    env.reset(seed=5)
    for _ in range(30):
        env.step(np.array([0.4, 0.3, -0.5, -1.0]))
    actions = np.array([[0.5, -0.5, 0.0, 1.0], [-0.2, 0.3, -0.2, -1.0], [0.0, 0.0, 0.0, 0.0]])
    predicted = task.simulate(env, actions)
    for a, p in zip(actions, predicted, strict=True):  # a twin replays the same steps, then takes the action
        twin = make_env("metaworld/pick-place-v3")
        twin.reset(seed=5)
        for _ in range(30):
            twin.step(np.array([0.4, 0.3, -0.5, -1.0]))
        np.testing.assert_allclose(p, twin.step(a)[0], atol=1e-6)
        twin.close()
    np.testing.assert_allclose(env.step(actions[1])[0], predicted[1], atol=1e-6)  # the env itself was left alone
    env.close()


def test_a_metaworld_object_fixed_to_its_frame_cannot_be_displaced():
    from vins_lerobot.eval.perturb import Perturbation

    with pytest.raises(ValueError, match="has no object to displace"):
        Perturbation("object", 0.05).check(get_task("metaworld/door-open-v3"))
    Perturbation("object", 0.05).check(get_task("metaworld/push-v3"))


@pytest.mark.slow
def test_vins_rl_collects_and_learns_on_metaworld_through_the_same_loop(reach_demos, tmp_path, train_config):
    from vins_lerobot.rl.vins_rl import RLConfig, RLError, train_rl, validate
    from vins_lerobot.training.in_memory import train

    trained = train(train_config("vins", reach_demos.out, tmp_path / "vins", steps=20), progress=False)
    checkpoint = trained.output_dir / "checkpoints" / "last" / "pretrained_model"
    with pytest.raises(RLError, match="multiple of n_envs x 500"):  # whole Meta-World episodes a stage
        validate(RLConfig(checkpoint, tmp_path / "bad", n_envs=2, n_collect=600))
    with pytest.raises(RLError, match="--her_k relabels goals with the success reward of a goal-conditioned Fetch"):
        validate(RLConfig(checkpoint, tmp_path / "bad", n_envs=2, n_collect=1000, her_k=4))
    cfg = RLConfig(checkpoint, tmp_path / "rl", env_steps=1000, n_collect=1000, n_envs=2, n_inner=5, batch_size=32,
                   eval_freq=1000, eval_episodes=2)
    validate(cfg)
    result = train_rl(cfg, progress=False, log=lambda *_: None)
    assert [row["env_steps"] for row in result["curve"]] == [0, 1000] and result["updates_this_run"] == 5
    assert json.loads((tmp_path / "rl/checkpoints/last/pretrained_model/config.json").read_text())["type"] == "vins"


def test_the_expert_reference_row_runs_on_metaworld():
    from vins_lerobot.eval.evaluate import EvalRequest, evaluate

    summary = evaluate(EvalRequest(None, task="metaworld/reach-v3", expert=True, n_episodes=2, workers=1),
                       progress=False)
    assert summary["success_rate"] == 1.0
    assert get_task("metaworld/reach-v3").episode_steps == EPISODE_STEPS


def stock_eval_on_metaworld(checkpoint: Path, task: str, tmp_path: Path) -> subprocess.CompletedProcess:
    """Stock lerobot-eval of a checkpoint on one episode of a Meta-World task (the plugin's env type)."""
    return subprocess.run(
        [str(Path(sys.executable).with_name("lerobot-eval")), f"--policy.path={checkpoint}", "--env.type=meta_world",
         f"--env.task={task}", "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={tmp_path / 'le'}"],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
        env={**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"})


@pytest.mark.slow
def test_stock_lerobot_eval_runs_a_metaworld_checkpoint(reach_demos, tmp_path, train_config):
    from vins_lerobot.training.in_memory import train

    result = train(train_config("vins", reach_demos.out, tmp_path / "vins", steps=10), progress=False)
    run = stock_eval_on_metaworld(result.output_dir / "checkpoints" / "last" / "pretrained_model", "reach-v3", tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    info = json.loads((tmp_path / "le/eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1


@pytest.mark.slow
def test_stock_lerobot_eval_refuses_a_fetch_checkpoint_on_metaworld_in_one_line(push_demos, tmp_path, train_config):
    from vins_lerobot.training.in_memory import train

    result = train(train_config("vins", push_demos.out, tmp_path / "vins", steps=4), progress=False)
    run = stock_eval_on_metaworld(result.output_dir / "checkpoints" / "last" / "pretrained_model", "push-v3", tmp_path)
    assert run.returncode == 1 and "Traceback" not in run.stderr, run.stderr[-3000:]
    errors = [line for line in run.stderr.splitlines() if "error" in line.lower()]
    assert len(errors) == 1 and errors[0].startswith("lerobot-eval: error: the policy takes a 25-dim observation.state"
                                                     " and this environment or dataset gives a 4-dim one"), errors


@pytest.mark.slow
def test_a_checkpoint_names_its_env_and_evaluates_with_its_dataset_gone(tmp_path, train_config):
    import shutil

    from vins_lerobot.eval.evaluate import EvalError, EvalRequest, resolve
    from vins_lerobot.training.in_memory import train

    demos = make_demos(DemoConfig(task="metaworld/reach-v3", n=1, seed=4, out=tmp_path / "demos"), progress=False)
    result = train(train_config("bc", demos.out, tmp_path / "bc", steps=4), progress=False)
    checkpoint = result.output_dir / "checkpoints" / "last" / "pretrained_model"
    saved = json.loads((checkpoint / "train_config.json").read_text())["env"]
    assert (saved["type"], saved["task"]) == ("meta_world", "reach-v3")  # LeRobot's own record of the env
    seeds = dataset_seeds(demos.out)
    shutil.rmtree(demos.out)
    task, eval_seeds, root = resolve(EvalRequest(checkpoint, n_episodes=20))
    assert task.env_id == "metaworld/reach-v3" and root is None and not set(eval_seeds) & seeds
    with pytest.raises(EvalError, match="trained on metaworld/reach-v3"):
        resolve(EvalRequest(checkpoint, task="metaworld/push-v3"))


@pytest.mark.slow
def test_replay_records_metaworld_rollouts_and_episodes_with_value_maps_over_the_hand(reach_demos, tmp_path,
                                                                                      train_config):
    import rerun.dataframe as rdf

    from vins_lerobot.checkpoints import load_policy
    from vins_lerobot.replay.replay import (
        ValueMapRequest,
        dataset_observations,
        open_dataset,
        replay_dataset,
        replay_rollouts,
    )
    from vins_lerobot.training.in_memory import train

    result = train(train_config("vins", reach_demos.out, tmp_path / "vins", steps=10), progress=False)
    policy, pre, post = load_policy(result.output_dir / "checkpoints" / "last" / "pretrained_model")
    dataset, task = open_dataset(reach_demos.out)
    maps = ValueMapRequest(every=250, size=5, png_prefix=tmp_path / "maps", policies=[("vins", policy, pre)],
                           demo_frames=dataset_observations(dataset, task))
    rolled = replay_rollouts(policy, pre, post, task, [7], tmp_path / "rollout.rrd", maps)
    assert rolled["rollouts"]["rollout_seed_7"]["frames"] == EPISODE_STEPS
    names = {c.entity_path for c in rdf.load_recording(str(tmp_path / "rollout.rrd")).schema().component_columns()}
    assert {"/rollout_seed_7/scene/gripper", "/rollout_seed_7/scene/candidates", "/rollout_seed_7/value_map"} <= names
    assert len(rolled["pngs"]) == 2  # steps 0 and 250
    replayed = replay_dataset(reach_demos.out, ["0"], tmp_path / "episode.rrd", maps)
    assert replayed["frames"] == {"episode_0": EPISODE_STEPS}
