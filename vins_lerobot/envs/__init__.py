from vins_lerobot.envs.fetch import (
    ACHIEVED_GOAL_NAMES,
    ACTION_DIM,
    ACTION_NAMES,
    FPS,
    GOAL_NAMES,
    TASKS,
    FetchTask,
    get_task,
    make_env,
)

__all__ = [
    "ACTION_DIM",
    "ACTION_NAMES",
    "ACHIEVED_GOAL_NAMES",
    "FPS",
    "GOAL_NAMES",
    "TASKS",
    "FetchTask",
    "get_task",
    "make_env",
]
