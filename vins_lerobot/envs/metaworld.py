"""Meta-World v3 tasks with state observations: the env, its feature layout and names
(its scripted experts are in experts/metaworld.py).

The 39-dim observation is split as LeRobot splits it: `observation.state` is the hand position and gripper
opening (LeRobot's `agent_pos`, obs[:4]); `observation.environment_state` is the rest (the objects, the previous
frame, and the goal at its end). Each `reset(seed=s)` draws the object and goal positions from `s` (Meta-World's
own goal sampler, seeded), so a seed is one of the task's goals; episodes last Meta-World's 500 steps and go on
after success, which is `info["success"]`.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from functools import cache
from importlib import resources

import gymnasium as gym
import numpy as np
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from vins_lerobot.envs.simulate import candidate_steps

FAMILY = "metaworld"
PACKAGES = ("metaworld",)  # what its envs come from: a dataset records their versions
FPS = 80  # 0.0025 s timestep x frame_skip 5
EPISODE_STEPS = 500  # Meta-World's max_path_length
ACTION_DIM = 4
ACTION_NAMES = ["dx", "dy", "dz", "gripper"]
HAND = slice(0, 3)
GRIPPER = 3
OBJECT_POS = slice(4, 7)  # the first object's position, in the full observation
GOAL = slice(36, 39)
STATE_DIMS = 4  # observation.state = obs[:4]

_XYZ = ("x", "y", "z")
_QUAT = ("qw", "qx", "qy", "qz")


def _frame_names(prefix: str = "") -> list[str]:
    return ([f"{prefix}hand_{c}" for c in _XYZ] + [f"{prefix}gripper_opening"]
            + [f"{prefix}object1_{c}" for c in _XYZ] + [f"{prefix}object1_{q}" for q in _QUAT]
            + [f"{prefix}object2_{c}" for c in _XYZ] + [f"{prefix}object2_{q}" for q in _QUAT])


OBSERVATION_NAMES = _frame_names() + _frame_names("prev_") + [f"goal_{c}" for c in _XYZ]
STATE_NAMES = OBSERVATION_NAMES[:STATE_DIMS]
ENVIRONMENT_STATE_NAMES = OBSERVATION_NAMES[STATE_DIMS:]

# The study's tasks: MT10's ten and four of the hard set (LeRobot's difficulty groups).
MT10 = ["reach-v3", "push-v3", "pick-place-v3", "door-open-v3", "drawer-open-v3", "drawer-close-v3",
        "button-press-topdown-v3", "peg-insert-side-v3", "window-open-v3", "window-close-v3"]
HARD = ["assembly-v3", "hand-insert-v3", "pick-out-of-hole-v3", "push-back-v3"]
OBJECTLESS = {"reach-v3"}  # tasks whose first object slot holds no object the hand moves


@cache
def lerobot_task_tables() -> dict:
    """LeRobot's own table of Meta-World tasks: descriptions and the scripted policy of each."""
    return json.loads(resources.files("lerobot.envs").joinpath("metaworld_config.json").read_text())


def task_names() -> list[str]:
    return sorted(lerobot_task_tables()["TASK_POLICY_MAPPING"])


@dataclass(frozen=True)
class MetaWorldTask:
    name: str  # the Meta-World task, e.g. push-v3
    family: str = FAMILY
    fps: int = FPS
    episode_steps: int = EPISODE_STEPS
    action_dim: int = ACTION_DIM
    robot_type: str = FAMILY
    state_names: tuple[str, ...] = tuple(STATE_NAMES)
    # A demonstration is kept when the goal was reached at any step (Meta-World's measure): some scripted policies
    # reach it and then nudge the object off (push-back-v3's expert: 20 of 20 at any step, 1 of 20 at the end).
    demo_success: str = "any"

    @property
    def env_id(self) -> str:
        return f"{FAMILY}/{self.name}"

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def has_object(self) -> bool:
        return self.name not in OBJECTLESS

    @property
    def instruction(self) -> str:
        return lerobot_task_tables()["TASK_DESCRIPTIONS"].get(self.name, self.name)

    action_names: tuple[str, ...] = tuple(ACTION_NAMES)
    relabels_goals: bool = False  # the goal is not the achieved position of anything HER could relabel with

    @staticmethod
    def observation_features() -> dict[str, dict]:
        """The observation features of the task's datasets, in the order `observation_frames` gives them."""
        return {
            OBS_STATE: {"dtype": "float32", "shape": (STATE_DIMS,), "names": list(STATE_NAMES)},
            OBS_ENV_STATE: {"dtype": "float32", "shape": (len(ENVIRONMENT_STATE_NAMES),),
                            "names": list(ENVIRONMENT_STATE_NAMES)},
        }

    @staticmethod
    def observation_frames(obs: np.ndarray) -> dict[str, np.ndarray]:
        """One env observation (the 39-dim vector) as the dataset's observation features."""
        obs = np.asarray(obs, dtype=np.float32)
        return {OBS_STATE: obs[:STATE_DIMS], OBS_ENV_STATE: obs[STATE_DIMS:]}

    @staticmethod
    def success(info: dict) -> bool:
        return bool(info["success"])

    @staticmethod
    def object_pos(obs: np.ndarray) -> np.ndarray:
        return np.asarray(obs[OBJECT_POS])

    # The replay's scene: the table top at z = 0 under Meta-World's hand space, which value maps cover.
    table = ((0.0, 0.7, -0.02), (0.55, 0.35, 0.02))
    off_table_z = -0.1  # m: an object below this has fallen off the table
    workspace_xy = ((-0.5, 0.5), (0.35, 1.0))
    action_metres = 0.01  # Meta-World's action_scale: a unit moves the mocap 1 cm

    def scene(self, frames: dict) -> dict:
        """Hand, goal and first object's positions of (a batch of) dataset frames."""
        hand, rest = frames[OBS_STATE], frames[OBS_ENV_STATE]
        obj = rest[..., OBJECT_POS.start - STATE_DIMS:OBJECT_POS.stop - STATE_DIMS]
        return {"grip": hand[..., HAND], "goal": rest[..., GOAL.start - STATE_DIMS:],
                "achieved": obj if self.has_object else hand[..., HAND], "object": obj if self.has_object else None}

    @property
    def movable_object(self) -> bool:
        """Whether the task's object sits on a free joint (a block, a peg, a nut) and can be displaced; a door,
        drawer, window or button is fixed to its frame."""
        return self.has_object and _free_object_joint(self.name) is not None

    def displace_object(self, env: MetaWorldEnv, dxy: np.ndarray, margin: float) -> np.ndarray:
        """Move the object `dxy` metres horizontally (kept `margin` inside the workspace) and stop it; the env's
        observation after the move (a perturbation)."""
        import mujoco

        u = env.env
        joint = _free_object_joint(self.name)
        qpos, dof = u.model.jnt_qposadr[joint], u.model.jnt_dofadr[joint]
        (x0, x1), (y0, y1) = self.workspace_xy
        u.data.qpos[qpos] = np.clip(u.data.qpos[qpos] + dxy[0], x0 + margin, x1 - margin)
        u.data.qpos[qpos + 1] = np.clip(u.data.qpos[qpos + 1] + dxy[1], y0 + margin, y1 - margin)
        u.data.qvel[dof:dof + 6] = 0.0
        mujoco.mj_forward(u.model, u.data)
        return u._get_obs().astype(np.float32)

    @staticmethod
    def simulate(env: MetaWorldEnv, actions: np.ndarray) -> list[np.ndarray]:
        """The observation one step of each action gives, from the env's current state, which it keeps (the
        oracle model). Besides MuJoCo's state, Meta-World's step reads the previous frame (the observation stacks
        it) and counts the episode's steps."""
        u = env.env

        def get():
            last = u._last_stable_obs
            return u._prev_obs.copy(), None if last is None else last.copy(), u.curr_path_length

        def put(saved) -> None:
            u._prev_obs, u._last_stable_obs, u.curr_path_length = saved[0].copy(), saved[1], saved[2]

        return candidate_steps(u.model, u.data, lambda a: env.step(a)[0], actions, (get, put))

    def move_gripper(self, frames: dict, x: np.ndarray, y: np.ndarray) -> dict:
        """Copies of one frame's observation features with the hand at each (x, y): a value map's states."""
        hand = np.repeat(np.asarray(frames[OBS_STATE], dtype=np.float32)[None], len(x), axis=0)
        hand[:, 0], hand[:, 1] = x, y
        rest = np.repeat(np.asarray(frames[OBS_ENV_STATE], dtype=np.float32)[None], len(x), axis=0)
        return {OBS_STATE: hand, OBS_ENV_STATE: rest}


@cache
def _free_object_joint(name: str) -> int | None:
    """The free joint whose body is the observation's first object at reset (None: the object is fixed)."""
    import mujoco

    env = MetaWorldEnv(name)
    try:
        obs, _ = env.reset(seed=0)
        model, data = env.env.model, env.env.data
        free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        distance = {j: np.linalg.norm(data.qpos[model.jnt_qposadr[j]:model.jnt_qposadr[j] + 3] - obs[OBJECT_POS])
                    for j in free}
        nearest = min(distance, key=distance.get, default=None)
        return nearest if nearest is not None and distance[nearest] < 0.05 else None
    finally:
        env.close()


def get_task(name_or_env_id: str) -> MetaWorldTask:
    """`push-v3` or `metaworld/push-v3`."""
    name = name_or_env_id.removeprefix(f"{FAMILY}/")
    if name not in lerobot_task_tables()["TASK_POLICY_MAPPING"]:
        raise ValueError(f"unknown Meta-World task {name_or_env_id!r}; choose one of: "
                         + ", ".join(f"{FAMILY}/{n}" for n in task_names()))
    return MetaWorldTask(name)


class MetaWorldEnv(gym.Env):
    """One Meta-World v3 task with its goal visible, seeded by `reset(seed=...)`, never terminating early."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}

    def __init__(self, task: str, render_mode: str | None = None, width: int = 480, height: int = 480):
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        self.task = get_task(task)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # mujoco's deprecation notices from Meta-World's constructors
            self.env = ALL_V3_ENVIRONMENTS[self.task.name](render_mode=render_mode, width=width, height=height)
        # What MT1 does per goal, with the goal drawn from the env's seeded generator rather than a fixed list of 50.
        self.env._partially_observable = False
        self.env.__dict__.pop("sawyer_observation_space", None)
        self.env._freeze_rand_vec = False
        self.env.seeded_rand_vec = True
        self.env._set_task_called = True
        self.env.max_path_length = EPISODE_STEPS
        self.render_mode = render_mode
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        space = self.env.sawyer_observation_space
        self.observation_space = gym.spaces.Box(space.low.astype(np.float32), space.high.astype(np.float32),
                                                dtype=np.float32)
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None or not self._seeded:
            self.env.seed(0 if seed is None else int(seed))
            self._seeded = True
        obs, info = self.env.reset()
        return obs.astype(np.float32), info

    def step(self, action):
        obs, reward, _, truncated, info = self.env.step(np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0))
        return obs.astype(np.float32), float(reward), False, bool(truncated), info

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()


def make_env(task: MetaWorldTask | str, render_mode: str | None = None, **kwargs) -> MetaWorldEnv:
    return MetaWorldEnv(task.name if isinstance(task, MetaWorldTask) else task, render_mode=render_mode, **kwargs)
