"""Perturbations: zero is no perturbation, the push and the displacement are the size asked, the same for every
method, evaluated through the same batched path; bad perturbations exit 2 before any episode."""

import json

import numpy as np
import pytest

from vins_lerobot.envs.fetch import GRIP_POS, OBJECT_POS, get_task, make_env
from vins_lerobot.eval.evaluate import EvalError, EvalRequest, evaluate, resolve
from vins_lerobot.eval.perturb import Perturbation, directions, parse_perturbation
from vins_lerobot.eval.rollout import ExpertActor, run_episodes
from vins_lerobot.experts.scripted import make_expert
from vins_lerobot.seeds import evaluation_seeds

SEEDS = evaluation_seeds(4, set())


def expert_run(task: str, perturbation=None, seeds=SEEDS):
    return [r.to_dict() for r in run_episodes(ExpertActor(make_expert(task)), get_task(task), seeds,
                                              perturbation=perturbation)]


@pytest.mark.parametrize("kind", ["gripper", "object"])
def test_zero_magnitude_is_the_unperturbed_episode(kind):
    assert expert_run("push", Perturbation(kind, 0.0)) == expert_run("push")


@pytest.mark.slow
def test_zero_magnitude_is_unperturbed_for_a_learned_policy_too(trained_checkpoints, tmp_path):
    plain = evaluate(EvalRequest(trained_checkpoints["vins"], n_episodes=10, workers=1, out_dir=tmp_path / "a"),
                     progress=False)
    zero = evaluate(EvalRequest(trained_checkpoints["vins"], n_episodes=10, workers=1, out_dir=tmp_path / "b",
                                perturbation=Perturbation("object", 0.0)), progress=False)
    assert (tmp_path / "a/records.jsonl").read_text() == (tmp_path / "b/records.jsonl").read_text()
    assert zero["perturbation"] == {"kind": "object", "magnitude": 0.0, "step": 10, "duration": 5}
    assert plain["perturbation"] is None
    pushed = evaluate(EvalRequest(trained_checkpoints["vins"], n_episodes=10, workers=1, out_dir=tmp_path / "c",
                                  perturbation=Perturbation("gripper", 0.2)), progress=False)
    assert json.loads((tmp_path / "c/summary.json").read_text())["perturbation"]["magnitude"] == 0.2
    assert pushed["n_episodes"] == 10


def _positions(task: str, seed: int, perturbation, steps: int):
    """Grip and object positions after `steps` steps of zero actions, with the perturbation applied."""
    from vins_lerobot.envs.tasks import get_task
    from vins_lerobot.eval.perturb import displace_objects, push_actions

    env, record = make_env(task), get_task(task)
    obs = env.reset(seed=seed)[0]
    dirs = directions([seed])
    for t in range(steps):
        obs = displace_objects(perturbation, t, [env], [obs], dirs, record)[0]
        obs = env.step(push_actions(perturbation, t, np.zeros((1, 4)), dirs, record)[0])[0]
    env.close()
    return obs["observation"][GRIP_POS], obs["observation"][OBJECT_POS], dirs[0]


def test_the_gripper_is_pushed_the_distance_asked_in_the_seeds_direction():
    seed = SEEDS[0]
    still, _, _ = _positions("push", seed, Perturbation("gripper", 0.0, step=2, duration=5), 12)
    moved, _, d = _positions("push", seed, Perturbation("gripper", 0.1, step=2, duration=5), 12)
    shift = moved - still
    assert 0.055 < np.linalg.norm(shift[:2]) < 0.075  # Fetch's gripper follows ~65% of a commanded mocap move
    assert shift[:2] @ d > 0.9 * np.linalg.norm(shift[:2])  # along the episode's direction
    assert abs(shift[2]) < 0.01


def test_the_object_is_displaced_the_distance_asked_and_stays_on_the_table():
    seed = SEEDS[1]
    _, still, _ = _positions("pick", seed, Perturbation("object", 0.0, step=3), 6)
    _, moved, d = _positions("pick", seed, Perturbation("object", 0.06, step=3), 6)
    assert np.allclose(moved[:2] - still[:2], 0.06 * d, atol=2e-3)
    assert moved[2] > 0.4  # on the table top


def test_directions_depend_on_the_episode_seed_only():
    a, b = directions([11, 22]), directions([22, 11])
    assert np.allclose(a, b[::-1]) and np.allclose(np.linalg.norm(a, axis=1), 1)
    assert not np.allclose(a[0], a[1])


def test_the_expert_recovers_from_a_displaced_object():
    records = expert_run("push", Perturbation("object", 0.06), seeds=evaluation_seeds(10, set()))
    assert sum(r["final_success"] for r in records) >= 8


@pytest.mark.parametrize("text, words", [
    ("wind:0.1", "unknown perturbation kind 'wind'"),
    ("gripper:-0.1", "magnitude must be a distance >= 0"),
    ("gripper:nan", "magnitude must be a distance >= 0"),
    ("gripper", "expected --perturb KIND:METRES"),
])
def test_bad_perturbations_are_named(text, words):
    with pytest.raises(ValueError, match=words):
        parse_perturbation(text)


def test_a_perturbation_outside_the_episode_or_without_an_object_is_refused(trained_checkpoints):
    with pytest.raises(ValueError, match="outside the 50-step episode"):
        Perturbation("gripper", 0.1, step=47).check(get_task("push"))
    with pytest.raises(ValueError, match="outside the 50-step episode"):
        Perturbation("object", 0.1, step=50).check(get_task("push"))
    with pytest.raises(ValueError, match="outside the 50-step episode"):
        Perturbation("gripper", 0.1, step=-1).check(get_task("push"))
    with pytest.raises(EvalError, match="FetchReach-v4 has no object"):
        resolve(EvalRequest(None, task="reach", expert=True, perturbation=Perturbation("object", 0.1)))
