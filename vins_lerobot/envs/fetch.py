"""Fetch task construction and the one source of truth for observation layout and feature names."""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from vins_lerobot.envs.simulate import candidate_steps

OBS_ACHIEVED_GOAL = "observation.achieved_goal"  # the datasets' key for achieved_goal (data/features.py imports it)

# Fetch steps at 25 Hz: 0.002 s timestep x 20 substeps.
FAMILY = "fetch"
PACKAGES = ("gymnasium-robotics",)  # what its envs come from: a dataset records their versions
FPS = 25
ACTION_DIM = 4
ACTION_SCALE = 0.05  # m: one unit of dx, dy or dz moves the gripper's mocap target this far
EPISODE_STEPS = 50  # gymnasium-robotics' time limit
# The table top the objects lie on (push.xml: a box at (1.3, 0.75) with half-sizes 0.25 x 0.35), m.
TABLE_X = (1.05, 1.55)
TABLE_Y = (0.40, 1.10)
ACTION_NAMES = ["dx", "dy", "dz", "gripper"]
GOAL_NAMES = ["goal_x", "goal_y", "goal_z"]
ACHIEVED_GOAL_NAMES = ["achieved_x", "achieved_y", "achieved_z"]

_XYZ = ("x", "y", "z")
REACH_STATE_NAMES = (
    [f"grip_pos_{c}" for c in _XYZ]
    + ["gripper_state_r", "gripper_state_l"]
    + [f"grip_velp_{c}" for c in _XYZ]
    + ["gripper_vel_r", "gripper_vel_l"]
)
OBJECT_STATE_NAMES = (
    [f"grip_pos_{c}" for c in _XYZ]
    + [f"object_pos_{c}" for c in _XYZ]
    + [f"object_rel_pos_{c}" for c in _XYZ]
    + ["gripper_state_r", "gripper_state_l"]
    + [f"object_rot_{c}" for c in _XYZ]
    + [f"object_velp_{c}" for c in _XYZ]
    + [f"object_velr_{c}" for c in _XYZ]
    + [f"grip_velp_{c}" for c in _XYZ]
    + ["gripper_vel_r", "gripper_vel_l"]
)

# Slices of the `observation` vector for the object tasks (gymnasium-robotics' order).
GRIP_POS = slice(0, 3)
OBJECT_POS = slice(3, 6)
OBJECT_JOINT = "object0:joint"  # the block's free joint in the Fetch models
OBJECT_REL_POS = slice(6, 9)
GRIPPER_STATE = slice(9, 11)


@dataclass(frozen=True)
class FetchTask:
    name: str  # short name used on the command line
    env_id: str
    state_names: tuple[str, ...]
    has_object: bool
    instruction: str  # the LeRobot `task` string of every frame
    family: str = FAMILY
    fps: int = FPS
    episode_steps: int = EPISODE_STEPS
    action_dim: int = ACTION_DIM
    robot_type: str = "fetch"
    demo_success: str = "final"  # a demonstration is kept when the goal is held at its last step

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    action_names: tuple[str, ...] = tuple(ACTION_NAMES)
    relabels_goals: bool = True  # the goal is a position the achieved goal can be relabelled with (HER)

    def observation_features(self) -> dict[str, dict]:
        """The observation features of the task's datasets, in the order `observation_frames` gives them."""
        return {
            OBS_STATE: {"dtype": "float32", "shape": (self.state_dim,), "names": list(self.state_names)},
            OBS_ENV_STATE: {"dtype": "float32", "shape": (3,), "names": list(GOAL_NAMES)},
            OBS_ACHIEVED_GOAL: {"dtype": "float32", "shape": (3,), "names": list(ACHIEVED_GOAL_NAMES)},
        }

    @staticmethod
    def observation_frames(obs: dict) -> dict[str, np.ndarray]:
        """One env observation (a dict) as the dataset's observation features."""
        return {OBS_STATE: obs["observation"], OBS_ENV_STATE: obs["desired_goal"],
                OBS_ACHIEVED_GOAL: obs["achieved_goal"]}

    @staticmethod
    def success(info: dict) -> bool:
        return bool(info["is_success"])

    @staticmethod
    def object_pos(obs: dict) -> np.ndarray:
        return obs["observation"][OBJECT_POS]

    # The replay's scene: the table (centre, half sizes; table0 of the Fetch scenes, its top at z = 0.4), the x-y box
    # value maps cover (the table top, where every goal and demonstration lies), and a unit action's reach in metres.
    table = ((1.3, 0.75, 0.2), (0.25, 0.35, 0.2))
    off_table_z = 0.3  # m: an object below this has fallen off the table
    workspace_xy = ((1.05, 1.55), (0.40, 1.10))
    action_metres = ACTION_SCALE

    def scene(self, frames: dict) -> dict:
        """Gripper, goal, achieved goal and object positions of (a batch of) dataset frames."""
        state = frames[OBS_STATE]
        return {"grip": state[..., GRIP_POS], "goal": frames[OBS_ENV_STATE],
                "achieved": frames.get(OBS_ACHIEVED_GOAL, state[..., OBJECT_POS if self.has_object else GRIP_POS]),
                "object": state[..., OBJECT_POS] if self.has_object else None}

    @property
    def movable_object(self) -> bool:
        return self.has_object

    def displace_object(self, env, dxy: np.ndarray, margin: float) -> dict:
        """Move the block `dxy` metres horizontally (kept `margin` inside the table) and stop it; the env's
        observation after the move (a perturbation)."""
        import mujoco

        u = env.unwrapped
        qpos = u._utils.get_joint_qpos(u.model, u.data, OBJECT_JOINT).copy()
        (x0, x1), (y0, y1) = TABLE_X, TABLE_Y
        qpos[0] = np.clip(qpos[0] + dxy[0], x0 + margin, x1 - margin)
        qpos[1] = np.clip(qpos[1] + dxy[1], y0 + margin, y1 - margin)
        u._utils.set_joint_qpos(u.model, u.data, OBJECT_JOINT, qpos)
        u._utils.set_joint_qvel(u.model, u.data, OBJECT_JOINT, np.zeros(6))
        mujoco.mj_forward(u.model, u.data)
        return u._get_obs()

    @staticmethod
    def simulate(env, actions: np.ndarray) -> list[dict]:
        """The observation one step of each action gives, from the env's current state, which it keeps (the
        oracle model; it reproduces env.step exactly on Reach and Push, to ~6e-4 on PickAndPlace)."""
        u = env.unwrapped
        return candidate_steps(u.model, u.data, lambda a: u.step(a)[0], actions)

    def move_gripper(self, frames: dict, x: np.ndarray, y: np.ndarray) -> dict:
        """Copies of one frame's observation features with the gripper at each (x, y): a value map's states."""
        state = np.repeat(np.asarray(frames[OBS_STATE], dtype=np.float32)[None], len(x), axis=0)
        state[:, GRIP_POS.start], state[:, GRIP_POS.start + 1] = x, y
        if self.has_object:  # keep the relative position consistent with the moved gripper
            state[:, OBJECT_REL_POS] = state[:, OBJECT_POS] - state[:, GRIP_POS]
        goal = np.repeat(np.asarray(frames[OBS_ENV_STATE], dtype=np.float32)[None], len(x), axis=0)
        return {OBS_STATE: state, OBS_ENV_STATE: goal}


TASKS: dict[str, FetchTask] = {
    "reach": FetchTask("reach", "FetchReach-v4", tuple(REACH_STATE_NAMES), False, "Move the gripper to the goal"),
    "push": FetchTask("push", "FetchPush-v4", tuple(OBJECT_STATE_NAMES), True, "Push the block to the goal"),
    "pick": FetchTask("pick", "FetchPickAndPlace-v4", tuple(OBJECT_STATE_NAMES), True, "Pick up the block and place it at the goal"),
}
TASK_BY_ENV_ID = {t.env_id: t for t in TASKS.values()}


def get_task(name_or_env_id: str) -> FetchTask:
    """Look a task up by its short name (`push`) or its gymnasium id (`FetchPush-v4`)."""
    if name_or_env_id in TASKS:
        return TASKS[name_or_env_id]
    if name_or_env_id in TASK_BY_ENV_ID:
        return TASK_BY_ENV_ID[name_or_env_id]
    known = ", ".join(list(TASKS) + list(TASK_BY_ENV_ID))
    raise ValueError(f"unknown Fetch task {name_or_env_id!r}; choose one of: {known}")


def _gymnasium_robotics():
    """Import gymnasium_robotics without the release notice it prints to stderr about Adroit envs."""
    with contextlib.redirect_stderr(io.StringIO()):
        import gymnasium_robotics
    return gymnasium_robotics


def make_env(task: FetchTask | str, render_mode: str | None = None, **kwargs) -> gym.Env:
    """A gymnasium-robotics Fetch env (v4, new mujoco bindings) with its 50-step time limit."""
    gym.register_envs(_gymnasium_robotics())
    task = get_task(task) if isinstance(task, str) else task
    return gym.make(task.env_id, render_mode=render_mode, **kwargs)
