"""The `fetch` and `meta_world` env types for stock lerobot-eval: `--env.type=fetch --env.task=FetchPush-v4`,
`--env.type=meta_world --env.task=push-v3` (LeRobot's own `metaworld` type gives pixels and a 4-dim state only).

Registering them is all the plugin's import does: the task tables (and gymnasium) load when a config is made, the
gym envs (envs/lerobot_env.py) when lerobot-eval makes one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

GYM_NAMESPACE = "vins_lerobot"
GYM_PACKAGE = "vins_lerobot.envs.lerobot_env"  # lerobot-eval imports it when the gym id is unknown: it registers them


def metaworld_gym_id(task: str) -> str:
    from vins_lerobot.envs import metaworld

    return f"{GYM_NAMESPACE}/metaworld-{metaworld.get_task(task).name}"


@EnvConfig.register_subclass("fetch")
@dataclass
class FetchEnvConfig(EnvConfig):
    """A Fetch task (FetchReach-v4, FetchPush-v4, FetchPickAndPlace-v4) as lerobot-eval sees it."""

    task: str | None = "FetchPush-v4"
    fps: int | None = None  # default: the task's
    render_mode: str = "rgb_array"
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
    )

    def __post_init__(self):
        from vins_lerobot.envs.fetch import ACTION_DIM, FPS, GOAL_NAMES, get_task

        task = get_task(self.task)
        self.task = task.env_id
        self.fps = self.fps or FPS
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(task.state_dim,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(len(GOAL_NAMES),)),
        }

    @property
    def package_name(self) -> str:
        return GYM_PACKAGE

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
    fps: int | None = None  # default: the task's
    episode_length: int | None = None  # default: Meta-World's max_path_length
    render_mode: str = "rgb_array"
    render_size: int = 128  # pixels of lerobot-eval's videos (Meta-World's default 480 costs more than the step)
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
    )

    def __post_init__(self):
        from vins_lerobot.envs import metaworld

        self.task = metaworld.get_task(self.task).name
        self.fps = self.fps or metaworld.FPS
        self.episode_length = self.episode_length or metaworld.EPISODE_STEPS
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(metaworld.ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(metaworld.STATE_DIMS,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV,
                                               shape=(len(metaworld.ENVIRONMENT_STATE_NAMES),)),
        }

    @property
    def package_name(self) -> str:
        return GYM_PACKAGE

    @property
    def gym_id(self) -> str:
        return metaworld_gym_id(self.task)

    @property
    def gym_kwargs(self) -> dict:
        return {"render_mode": self.render_mode, "width": self.render_size, "height": self.render_size}


# A task family (its module's FAMILY, spelled here: those modules load gymnasium) -> its LeRobot env config, made
# from a task's env id.
ENV_CONFIGS = {"fetch": FetchEnvConfig, "metaworld": MetaWorldStateEnvConfig}


def env_config(task) -> EnvConfig | None:
    """The LeRobot env config of a task record; None for a family lerobot-eval cannot run."""
    return ENV_CONFIGS[task.family](task=task.env_id) if task.family in ENV_CONFIGS else None


def env_id_of(env: dict) -> str | None:
    """The env id a train_config.json's `env` ({"type": ..., "task": ...}) names; None for a type of no family here."""
    from vins_lerobot.envs.tasks import FAMILIES

    family = next((f for f, cls in ENV_CONFIGS.items() if EnvConfig.get_choice_name(cls) == env.get("type")), None)
    if family is None or not env.get("task"):
        return None
    try:
        return FAMILIES[family].get_task(env["task"]).env_id
    except ValueError:
        return None
