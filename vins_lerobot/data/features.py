"""LeRobot feature keys and specs of the demonstration datasets: the one source of truth for both."""

from __future__ import annotations

import numpy as np

from vins_lerobot.envs.fetch import OBS_ACHIEVED_GOAL  # noqa: F401  (a dataset key; importers read it from here)

OBS_STATE = "observation.state"  # the env's `observation` vector
# desired_goal, under LeRobot's key for what the robot's state does not hold: stock policies (Diffusion) read it
# as their environment input, and lerobot-eval hands an env's `environment_state` over under it.
OBS_GOAL = "observation.environment_state"  # Meta-World: everything but the hand, the goal last
OBS_IMAGE = "observation.images.front"
ACTION = "action"  # the clean expert action: the label
# What the env actually executed (label + injected noise, clipped); the dynamics model needs it. Not
# named `action*` so LeRobot does not take it for a second action output.
EXECUTED_ACTION = "executed_action"
REWARD = "next.reward"
DONE = "next.done"
SUCCESS = "next.success"

DEFAULT_VIDEO_SIZE = 128  # pixels, square


def observation_features(task) -> dict[str, dict]:
    """The observation features of a task's datasets, in the order `observation_frames` gives them."""
    return task.observation_features()


def observation_frames(task, obs) -> dict[str, np.ndarray]:
    """One env observation as the dataset's observation features."""
    return task.observation_frames(obs)


def observation_batch(task, observations: list) -> dict:
    """Env observations -> the dataset's feature keys, batched as float32 tensors."""
    import torch

    frames = [observation_frames(task, o) for o in observations]
    return {k: torch.as_tensor(np.stack([f[k] for f in frames]), dtype=torch.float32) for k in frames[0]}


def demo_features(task, video_size: int | None = None) -> dict[str, dict]:
    """Features of a demonstration dataset of `task`; `video_size` adds the camera stream."""
    action_names = list(task.action_names)
    features = {
        **observation_features(task),
        ACTION: {"dtype": "float32", "shape": (task.action_dim,), "names": action_names},
        EXECUTED_ACTION: {"dtype": "float32", "shape": (task.action_dim,), "names": action_names},
        REWARD: {"dtype": "float32", "shape": (1,), "names": None},
        DONE: {"dtype": "bool", "shape": (1,), "names": None},
        SUCCESS: {"dtype": "bool", "shape": (1,), "names": None},
    }
    if video_size:
        features[OBS_IMAGE] = {
            "dtype": "video",
            "shape": (video_size, video_size, 3),
            "names": ["height", "width", "channels"],
        }
    return features
