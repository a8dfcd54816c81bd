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


def episode_outcomes(records: list[EpisodeRecord]) -> dict:
    """Every episode's outcome, in evaluation-seed order, as '0'/'1' strings (for paired differences)."""
    return {"first_seed": records[0].seed if records else None,
            "success": "".join("01"[r.success] for r in records),
            "final_success": "".join("01"[r.final_success] for r in records)}


def outcome_array(outcomes: str) -> np.ndarray:
    """One measure's '0'/'1' string from `episode_outcomes`, back as a float array an episode an entry."""
    return np.array([c == "1" for c in outcomes], dtype=float)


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


class PolicyActor:
    """run_episodes' actor for a LeRobot policy and its processors: one batched select_action a step (with `oracle`,
    the search's candidates scored by the simulator: eval/oracle.py). `last` holds the step's preprocessed batch and
    the action before the postprocessor, what on_step sees."""

    def __init__(self, policy, preprocessor, postprocessor, oracle: bool = False):
        self.policy, self.preprocessor, self.postprocessor, self.oracle = policy, preprocessor, postprocessor, oracle
        self.last = (None, None)

    def reset(self, seed: int | None = None) -> None:
        self.policy.reset() if seed is None else self.policy.reset(seed=seed)

    def __call__(self, task, envs: list, observations: list) -> np.ndarray:
        batch = self.preprocessor(observation_batch(task, observations))
        chosen = self.choose(task, envs, observations, batch)
        self.last = (batch, chosen)
        return self.postprocessor(chosen).cpu().numpy()

    def choose(self, task, envs: list, observations: list, batch: dict) -> torch.Tensor:
        """The normalised action for the preprocessed `batch`."""
        if self.oracle:
            from vins_lerobot.eval.oracle import oracle_induced_action

            return oracle_induced_action(self.policy, self.preprocessor, task, envs, batch)
        return self.policy.select_action(batch)


class ExpertActor:
    """run_episodes' actor for a scripted expert: a function of one observation (experts/)."""

    def __init__(self, expert: Callable):
        self.expert = expert
        self.last = (None, None)

    def __call__(self, task, envs: list, observations: list) -> np.ndarray:
        return np.stack([self.expert(o) for o in observations])


@torch.no_grad()
def run_episodes(act, task, seeds: list[int], envs: list | None = None, perturbation=None,
                 on_step: Callable | None = None, reset_seed: int | None = None) -> list[EpisodeRecord]:
    """Roll `act` (PolicyActor, ExpertActor: a function of the task, the envs and their observations that returns
    the envs' actions) out once per seed, the seeds of a batch stepped together; records in the order of `seeds`.
    Given `envs`, the seeds run in batches of that many.

    `act.reset()` is called once a batch (`reset(seed=reset_seed)` when given: VINS+RL's fresh search noise for
    every batch it collects), so a batch of the same seeds gives the same episodes. `perturbation`
    (eval/perturb.py) disturbs every episode the same way. `on_step(t, batch, action, steps)` sees each step: the
    actor's `last` (the preprocessed observations, the policy's action before the postprocessor) and every env's
    (obs, reward, terminated, truncated, info).
    """
    if envs is not None and len(seeds) > len(envs):
        return [record for i in range(0, len(seeds), len(envs))
                for record in run_episodes(act, task, seeds[i:i + len(envs)], envs, perturbation, on_step, reset_seed)]
    from vins_lerobot.eval.perturb import directions, displace_objects, push_actions

    own_envs = envs is None
    envs = envs[: len(seeds)] if envs is not None else [make_env(task) for _ in seeds]
    try:
        observations = [env.reset(seed=s)[0] for env, s in zip(envs, seeds, strict=True)]
        if hasattr(act, "reset"):
            act.reset() if reset_seed is None else act.reset(seed=reset_seed)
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
            action = act(task, envs, observations)
            if perturbation is not None:
                action = push_actions(perturbation, t, action, dirs, task)
            steps = [env.step(a) for env, a in zip(envs, action, strict=True)]
            if on_step is not None:
                on_step(t, *act.last, steps)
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


__all__ = ["OUTCOMES", "EpisodeRecord", "ExpertActor", "PolicyActor", "classify", "episode_outcomes", "outcome_array",
           "run_episodes"]
