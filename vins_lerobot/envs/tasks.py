"""The task registry: a task name on the command line -> its task record and env, one family a line.

Fetch tasks are named `reach`, `push`, `pick` (or their gymnasium ids); another family's `<family>/<task>`, e.g.
`metaworld/push-v3`. A family is a module with `get_task(name)` and `make_env(task, render_mode, **kwargs)` whose task
records follow `Task`; docs/data.md ("A new task family") shows one in full.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from vins_lerobot.envs import fetch, metaworld

FAMILIES = {fetch.FAMILY: fetch, metaworld.FAMILY: metaworld}  # a new family: one line here (and its expert)
DEFAULT_FAMILY = fetch.FAMILY  # names without a "<family>/" prefix


class Task(Protocol):
    """What datasets, training and evaluation ask of a task record (docs/data.md adds a family with one)."""

    name: str
    env_id: str  # the name datasets record; get_task(env_id) gives the record back
    family: str  # its key in FAMILIES
    fps: int
    episode_steps: int  # the time limit: every episode lasts this many steps
    action_dim: int
    action_names: tuple[str, ...]
    state_names: tuple[str, ...]
    robot_type: str
    has_object: bool  # an object the robot moves (the outcome classes follow it)
    instruction: str  # the LeRobot `task` string of every frame
    demo_success: str  # "final" (held at the last step) or "any": which demonstrations are kept
    relabels_goals: bool  # the goal is an achieved position (HER can relabel it)

    def observation_features(self) -> dict[str, dict]: ...
    def observation_frames(self, obs: Any) -> dict[str, np.ndarray]: ...
    def success(self, info: dict) -> bool: ...


class SceneTask(Task, Protocol):
    """What the perturbations, the oracle model and the replay's value maps ask beyond `Task` (FetchTask and
    MetaWorldTask have it all)."""

    table: tuple  # the table's box (centre, half sizes)
    off_table_z: float  # m: an object below this has fallen off the table
    workspace_xy: tuple  # the x-y box value maps cover
    action_metres: float  # how far one action unit moves the gripper

    @property
    def state_dim(self) -> int: ...
    @property
    def movable_object(self) -> bool: ...
    def object_pos(self, obs: Any) -> np.ndarray: ...
    def scene(self, frames: dict) -> dict: ...
    def simulate(self, env, actions: np.ndarray) -> list: ...
    def displace_object(self, env, dxy: np.ndarray, margin: float) -> Any: ...
    def move_gripper(self, frames: dict, x: np.ndarray, y: np.ndarray) -> dict: ...


def get_task(name_or_env_id: str) -> Task:
    """The task record of a command-line name or a dataset's env id."""
    family, _, rest = name_or_env_id.partition("/")
    if rest and family in FAMILIES:
        return FAMILIES[family].get_task(name_or_env_id)
    try:
        return FAMILIES[DEFAULT_FAMILY].get_task(name_or_env_id)
    except ValueError:
        raise ValueError(f"unknown task {name_or_env_id!r}; choose a Fetch task ({', '.join(fetch.TASKS)}) or one"
                         f" of {', '.join(f'{f}/<task>' for f in FAMILIES if f != DEFAULT_FAMILY)} (e.g."
                         " metaworld/push-v3)") from None


def make_env(task: Task | str, render_mode: str | None = None, **kwargs):
    task = get_task(task) if isinstance(task, str) else task
    return FAMILIES[task.family].make_env(task, render_mode=render_mode, **kwargs)
