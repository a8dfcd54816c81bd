"""Policy rollouts in MuJoCo: several envs stepped in lockstep, one batched policy call per step."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch

from vins_lerobot.data.features import observation_batch
from vins_lerobot.envs.tasks import make_env

MOVED_DISTANCE = 0.01  # m: less than this, the object was never moved
OUTCOMES = ("success", "reached_goal_then_left", "moved_not_to_goal", "never_moved_object", "knocked_off_table")


@dataclass
class EpisodeRecord:
    seed: int
    success: bool  # the goal reached at some step (the paper's metric)
    final_success: bool  # at the last step
    steps_to_success: int | None
    episode_return: float
    outcome: str  # one of OUTCOMES

    def to_dict(self) -> dict:
        return asdict(self)


def classify(first_success: int | None, final_success: bool, object_path: np.ndarray | None,
             off_table_z: float | None = 0.3) -> str:
    """Where an episode ended up; for Reach (no object) only the success classes and 'moved_not_to_goal'."""
    if final_success:
        return "success"
    if first_success is not None:
        return "reached_goal_then_left"
    if object_path is not None:
        if object_path[:, 2].min() < off_table_z:  # the task's table height (Fetch's default)
            return "knocked_off_table"
        if np.linalg.norm(object_path - object_path[0], axis=1).max() < MOVED_DISTANCE:
            return "never_moved_object"
    return "moved_not_to_goal"


@torch.no_grad()
def run_episodes(policy, preprocessor, postprocessor, task, seeds: list[int], oracle: bool = False,
                 envs: list | None = None, perturbation=None, expert=None, on_step: Callable | None = None,
                 reset_seed: int | None = None) -> list[EpisodeRecord]:
    """Roll `policy` out once per seed, all seeds stepped together; records in the order of `seeds`.

    `policy.reset()` is called once for the batch (`reset(seed=reset_seed)` when given: VINS+RL's fresh search
    noise for every batch it collects), so a batch of the same seeds gives the same episodes.
    `perturbation` (eval/perturb.py) disturbs every episode the same way; `expert` (a scripted expert, a
    function of one observation) acts instead of a policy, through the same loop. `on_step(t, batch, action,
    steps)` sees each step: the preprocessed observations, the policy's action before the postprocessor, and
    every env's (obs, reward, terminated, truncated, info).
    """
    from vins_lerobot.eval.oracle import oracle_induced_action
    from vins_lerobot.eval.perturb import directions, displace_objects, push_actions

    own_envs = envs is None
    envs = envs[: len(seeds)] if envs is not None else [make_env(task) for _ in seeds]
    try:
        observations = [env.reset(seed=s)[0] for env, s in zip(envs, seeds, strict=True)]
        if policy is not None:
            policy.reset() if reset_seed is None else policy.reset(seed=reset_seed)
        dirs = directions(seeds) if perturbation is not None else None
        n = len(seeds)
        returns = np.zeros(n)
        first_success: list[int | None] = [None] * n
        final = [False] * n
        paths = [[task.object_pos(o)] for o in observations] if task.has_object else None
        done, t = False, 0
        while not done:
            if perturbation is not None:
                observations = displace_objects(perturbation, t, envs, observations, dirs, task)
            if expert is not None:
                action = np.stack([expert(o) for o in observations])
            else:
                batch = preprocessor(observation_batch(task, observations))
                if oracle:
                    action = oracle_induced_action(policy, preprocessor, task, envs, batch)
                else:
                    action = policy.select_action(batch)
                chosen, action = action, postprocessor(action).cpu().numpy()
            if perturbation is not None:
                action = push_actions(perturbation, t, action, dirs, task)
            steps = [env.step(a) for env, a in zip(envs, action, strict=True)]
            if on_step is not None:
                on_step(t, batch, chosen, steps)
            observations = []
            t += 1
            for i, (obs, reward, terminated, truncated, info) in enumerate(steps):
                observations.append(obs)
                returns[i] += reward
                final[i] = task.success(info)
                if final[i] and first_success[i] is None:
                    first_success[i] = t
                if paths is not None:
                    paths[i].append(task.object_pos(obs))
                done = terminated or truncated
        return [
            EpisodeRecord(seeds[i], first_success[i] is not None, final[i], first_success[i], float(returns[i]),
                          classify(first_success[i], final[i], np.asarray(paths[i]) if paths else None,
                                   task.off_table_z if paths else None))
            for i in range(n)
        ]
    finally:
        if own_envs:
            for env in envs:
                env.close()


__all__ = ["OUTCOMES", "EpisodeRecord", "classify", "run_episodes"]
