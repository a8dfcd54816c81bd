"""The `fetch` and `meta_world` env types for stock lerobot-eval: `--env.type=fetch --env.task=FetchPush-v4`,
`--env.type=meta_world --env.task=push-v3` (LeRobot's own `metaworld` type gives pixels and a 4-dim state only).

lerobot-eval maps only a few raw observation keys (`agent_pos` -> observation.state,
`environment_state` -> observation.environment_state); the env hands the goal over under the latter, the key our
datasets give it.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import weakref
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from vins_lerobot.envs import fetch, metaworld
from vins_lerobot.envs.fetch import FPS, TASKS, get_task, make_env

GYM_NAMESPACE = "vins_lerobot"
os.environ.setdefault("MUJOCO_GL", "egl")  # lerobot-eval renders videos; headless needs EGL


class ClosedAtExit:
    """An env that closes itself (its EGL context) at exit once it has rendered: an error that ends a stock
    lerobot-eval run skips its env.close(), and MuJoCo's renderer then prints EGL tracebacks after the error line.
    Registered after the first frame, so it runs before MuJoCo's own exit hook (made with the first context)
    terminates the EGL display."""

    _close_registered = False

    def render(self):
        frame = self.env.render()
        if not self._close_registered:
            self._close_registered = True
            ref = weakref.ref(self)
            atexit.register(lambda: (alive := ref()) is not None and _close_quietly(alive))
        return frame


def _close_quietly(env) -> None:
    with contextlib.suppress(Exception):
        env.close()


class LeRobotFetchObservation(ClosedAtExit, gym.ObservationWrapper):
    """Fetch's dict observation as lerobot-eval's keys: agent_pos (the state) and environment_state (the goal)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        space = env.observation_space
        self.observation_space = gym.spaces.Dict(
            {"agent_pos": space["observation"], "environment_state": space["desired_goal"]}
        )
        self.task = get_task(env.spec.id).instruction if env.spec else ""

    def observation(self, observation: dict) -> dict:
        return {
            "agent_pos": observation["observation"].astype(np.float32),
            "environment_state": observation["desired_goal"].astype(np.float32),
        }


def make_lerobot_fetch_env(task: str, render_mode: str | None = None, **kwargs) -> gym.Env:
    return LeRobotFetchObservation(make_env(task, render_mode=render_mode, **kwargs))


class LeRobotMetaWorldObservation(ClosedAtExit, gym.Wrapper):
    """Meta-World's 39-dim observation as lerobot-eval's keys (agent_pos: hand and gripper; environment_state: the
    rest, as our datasets store them), and its `info["success"]` as lerobot-eval's `is_success`."""

    def __init__(self, env: metaworld.MetaWorldEnv):
        super().__init__(env)
        n = metaworld.STATE_DIMS
        low, high = env.observation_space.low, env.observation_space.high
        self.observation_space = gym.spaces.Dict({
            "agent_pos": gym.spaces.Box(low[:n], high[:n], dtype=np.float32),
            "environment_state": gym.spaces.Box(low[n:], high[n:], dtype=np.float32)})
        self.task = env.task.instruction

    def _split(self, obs: np.ndarray) -> dict:
        n = metaworld.STATE_DIMS
        return {"agent_pos": obs[:n].astype(np.float32), "environment_state": obs[n:].astype(np.float32)}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._split(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._split(obs), reward, terminated, truncated, {**info, "is_success": bool(info["success"])}


def make_lerobot_metaworld_env(task: str, render_mode: str | None = None, **kwargs) -> gym.Env:
    return LeRobotMetaWorldObservation(metaworld.make_env(task, render_mode=render_mode, **kwargs))


def metaworld_gym_id(task: str) -> str:
    return f"{GYM_NAMESPACE}/metaworld-{metaworld.get_task(task).name}"


def register_gym_ids() -> None:
    for task in TASKS.values():
        env_id = f"{GYM_NAMESPACE}/{task.env_id}"
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=make_lerobot_fetch_env, kwargs={"task": task.env_id})
    for name in metaworld.task_names():
        if metaworld_gym_id(name) not in gym.registry:
            gym.register(metaworld_gym_id(name), entry_point=make_lerobot_metaworld_env, kwargs={"task": name},
                         max_episode_steps=metaworld.EPISODE_STEPS)


@EnvConfig.register_subclass("fetch")
@dataclass
class FetchEnvConfig(EnvConfig):
    """A Fetch task (FetchReach-v4, FetchPush-v4, FetchPickAndPlace-v4) as lerobot-eval sees it."""

    task: str | None = "FetchPush-v4"
    fps: int = FPS
    render_mode: str = "rgb_array"
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
    )

    def __post_init__(self):
        task = get_task(self.task)
        self.task = task.env_id
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(4,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(task.state_dim,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(3,)),
        }

    @property
    def package_name(self) -> str:
        return "vins_lerobot.envs.lerobot_env"  # lerobot-eval imports it when the gym id is unknown

    @property
    def gym_id(self) -> str:
        return f"{GYM_NAMESPACE}/{self.task}"

    @property
    def gym_kwargs(self) -> dict:
        return {"render_mode": self.render_mode}


# Not "metaworld_state": LeRobot's make_env sends every type whose name contains "metaworld" to its own pixel env.
@EnvConfig.register_subclass("meta_world")
@dataclass
class MetaWorldStateEnvConfig(EnvConfig):
    """A Meta-World v3 task with state observations (hand and gripper; the objects, previous frame and goal)."""

    task: str | None = "push-v3"
    fps: int = metaworld.FPS
    episode_length: int = metaworld.EPISODE_STEPS
    render_mode: str = "rgb_array"
    render_size: int = 128  # pixels of lerobot-eval's videos (Meta-World's default 480 costs more than the step)
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
    )

    def __post_init__(self):
        self.task = metaworld.get_task(self.task).name
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(metaworld.ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(metaworld.STATE_DIMS,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV,
                                               shape=(len(metaworld.ENVIRONMENT_STATE_NAMES),)),
        }

    @property
    def package_name(self) -> str:
        return "vins_lerobot.envs.lerobot_env"

    @property
    def gym_id(self) -> str:
        return metaworld_gym_id(self.task)

    @property
    def gym_kwargs(self) -> dict:
        return {"render_mode": self.render_mode, "width": self.render_size, "height": self.render_size}


# A task family -> the LeRobot env config of one of its tasks.
ENV_CONFIGS = {fetch.FAMILY: lambda task: FetchEnvConfig(task=task.env_id),
               metaworld.FAMILY: lambda task: MetaWorldStateEnvConfig(task=task.name)}

register_gym_ids()
