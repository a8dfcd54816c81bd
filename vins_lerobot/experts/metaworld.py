"""Meta-World's own scripted policies, as experts of its tasks."""

from __future__ import annotations

import warnings

import numpy as np

from vins_lerobot.envs.metaworld import MetaWorldTask, lerobot_task_tables


class MetaWorldExpert:
    """Meta-World's scripted policy of a task (the one LeRobot maps it to), as a function of one observation."""

    version = "metaworld-3.0.0"

    def __init__(self, task: MetaWorldTask):
        from metaworld import policies

        self.name = lerobot_task_tables()["TASK_POLICY_MAPPING"][task.name]
        self.policy = getattr(policies, self.name)()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "Constant(s) may be too high": the env clips to [-1, 1], as do we
            return np.asarray(self.policy.get_action(np.asarray(obs, dtype=np.float64)), dtype=np.float64)
