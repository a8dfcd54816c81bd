"""The LeRobot plugin registers our policy and env types, and does nothing else on import."""

import json
import os
import subprocess
import sys

PROBE = """
import json, os, sys
import lerobot_policy_vins
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
loaded = [m for m in ("gymnasium", "mujoco", "metaworld", "gymnasium_robotics", "vins_lerobot.envs.fetch",
                      "vins_lerobot.envs.metaworld", "vins_lerobot.envs.lerobot_env") if m in sys.modules]
types = {"policies": sorted(PreTrainedConfig.get_known_choices()), "envs": sorted(EnvConfig.get_known_choices())}
print(json.dumps({"loaded": loaded, "mujoco_gl": os.environ.get("MUJOCO_GL"), **types}))
"""


def test_importing_the_plugin_registers_the_types_and_loads_no_simulator_or_task_table():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=300, check=True)
    probe = json.loads(out.stdout.strip().splitlines()[-1])
    assert probe["loaded"] == [] and probe["mujoco_gl"] is None, probe
    assert {"bc", "vins", "iql"} <= set(probe["policies"]) and {"fetch", "meta_world"} <= set(probe["envs"])


def test_an_env_config_takes_its_task_s_shapes_and_rate():
    from vins_lerobot.envs import fetch, metaworld
    from vins_lerobot.envs.lerobot_config import FetchEnvConfig, MetaWorldStateEnvConfig

    pick = FetchEnvConfig(task="pick")
    assert pick.task == "FetchPickAndPlace-v4" and pick.fps == fetch.FPS
    assert pick.features["agent_pos"].shape == (fetch.get_task("pick").state_dim,)
    assert pick.features["action"].shape == (fetch.ACTION_DIM,)
    push = MetaWorldStateEnvConfig(task="push-v3")
    assert (push.fps, push.episode_length) == (metaworld.FPS, metaworld.EPISODE_STEPS)
    assert push.features["environment_state"].shape == (len(metaworld.ENVIRONMENT_STATE_NAMES),)
