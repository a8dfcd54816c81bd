"""LeRobot feature keys and specs of the demonstration datasets: the one source of truth for both."""

from __future__ import annotations

from vins_lerobot.envs.fetch import (
    ACHIEVED_GOAL_NAMES,
    ACTION_DIM,
    ACTION_NAMES,
    GOAL_NAMES,
    FetchTask,
)

OBS_STATE = "observation.state"  # the env's `observation` vector
# desired_goal, under LeRobot's key for what the robot's state does not hold: stock policies (Diffusion) read it
# as their environment input, and lerobot-eval hands an env's `environment_state` over under it.
OBS_GOAL = "observation.environment_state"
LEGACY_OBS_GOAL = "observation.goal"  # the goal's key in datasets and checkpoints made before
OBS_ACHIEVED_GOAL = "observation.achieved_goal"
OBS_IMAGE = "observation.images.front"
ACTION = "action"  # the clean expert action: the label
# What the env actually executed (label + injected noise, clipped); the dynamics model needs it. Not
# named `action*` so LeRobot does not take it for a second action output.
EXECUTED_ACTION = "executed_action"
REWARD = "next.reward"
DONE = "next.done"
SUCCESS = "next.success"

DEFAULT_VIDEO_SIZE = 128  # pixels, square


def demo_features(task: FetchTask, video_size: int | None = None) -> dict[str, dict]:
    """Features of a demonstration dataset of `task`; `video_size` adds the camera stream."""
    features = {
        OBS_STATE: {"dtype": "float32", "shape": (task.state_dim,), "names": list(task.state_names)},
        OBS_GOAL: {"dtype": "float32", "shape": (3,), "names": list(GOAL_NAMES)},
        OBS_ACHIEVED_GOAL: {"dtype": "float32", "shape": (3,), "names": list(ACHIEVED_GOAL_NAMES)},
        ACTION: {"dtype": "float32", "shape": (ACTION_DIM,), "names": list(ACTION_NAMES)},
        EXECUTED_ACTION: {"dtype": "float32", "shape": (ACTION_DIM,), "names": list(ACTION_NAMES)},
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
