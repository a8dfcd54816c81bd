"""The gym envs behind the `fetch` and `meta_world` env types of stock lerobot-eval (envs/lerobot_config.py), which
imports this module when it makes one.

lerobot-eval maps only a few raw observation keys (`agent_pos` -> observation.state,
`environment_state` -> observation.environment_state); the env hands the goal over under the latter, the key our
datasets give it.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import weakref

import gymnasium as gym
import numpy as np

from vins_lerobot.envs import metaworld
from vins_lerobot.envs.fetch import TASKS, get_task, make_env
from vins_lerobot.envs.lerobot_config import GYM_NAMESPACE, metaworld_gym_id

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


def register_gym_ids() -> None:
    for task in TASKS.values():
        env_id = f"{GYM_NAMESPACE}/{task.env_id}"
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=make_lerobot_fetch_env, kwargs={"task": task.env_id})
    for name in metaworld.task_names():
        if metaworld_gym_id(name) not in gym.registry:
            gym.register(metaworld_gym_id(name), entry_point=make_lerobot_metaworld_env, kwargs={"task": name},
                         max_episode_steps=metaworld.EPISODE_STEPS)


register_gym_ids()
