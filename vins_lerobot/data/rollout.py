"""Expert rollouts in MuJoCo, as per-episode arrays keyed by the dataset's feature names."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from vins_lerobot.data.features import (
    ACTION,
    DONE,
    EXECUTED_ACTION,
    OBS_IMAGE,
    REWARD,
    SUCCESS,
    observation_features,
    observation_frames,
)


@dataclass
class Episode:
    seed: int  # the env.reset seed
    frames: dict[str, np.ndarray]  # feature key -> array of shape (T, *feature shape)
    success: bool  # the task's success at the last step
    success_any: bool  # at any step (the paper's metric)

    @property
    def length(self) -> int:
        return len(self.frames[ACTION])

    def succeeded(self, task) -> bool:
        """Whether the episode counts as a success by the task's rule for keeping demonstrations."""
        return self.success_any if task.demo_success == "any" else self.success


def rollout(
    env: gym.Env,
    task,
    expert,
    seed: int,
    noise: float = 0.0,
    noise_rng: np.random.Generator | None = None,
    render: bool = False,
) -> Episode:
    """One episode: the expert's clean action is the label, `noise` * N(0, 1) is added to what is executed."""
    obs, _ = env.reset(seed=seed)
    observation_keys = list(observation_features(task))
    columns: dict[str, list] = {k: [] for k in (*observation_keys, ACTION, EXECUTED_ACTION, REWARD, DONE, SUCCESS)}
    if render:
        columns[OBS_IMAGE] = []
    success_any = False
    done = False
    while not done:
        label = np.clip(expert(obs), -1.0, 1.0)
        executed = label
        if noise > 0:
            executed = np.clip(label + noise * noise_rng.standard_normal(label.shape), -1.0, 1.0)
        for key, value in observation_frames(task, obs).items():
            columns[key].append(value)
        if render:
            columns[OBS_IMAGE].append(env.render())
        obs, reward, terminated, truncated, info = env.step(executed)
        done = terminated or truncated
        success = task.success(info)
        success_any |= success
        columns[ACTION].append(label)
        columns[EXECUTED_ACTION].append(executed)
        columns[REWARD].append([reward])
        columns[DONE].append([done])
        columns[SUCCESS].append([success])
    frames = {k: np.asarray(v, dtype=np.float32) for k, v in columns.items() if k not in (DONE, SUCCESS, OBS_IMAGE)}
    frames[DONE] = np.asarray(columns[DONE], dtype=bool)
    frames[SUCCESS] = np.asarray(columns[SUCCESS], dtype=bool)
    if render:
        frames[OBS_IMAGE] = np.asarray(columns[OBS_IMAGE], dtype=np.uint8)
    return Episode(seed=seed, frames=frames, success=success, success_any=success_any)
