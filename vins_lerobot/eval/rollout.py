"""Policy rollouts in MuJoCo: several envs stepped in lockstep, one batched policy call per step."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from vins_lerobot.data.features import OBS_ACHIEVED_GOAL, OBS_GOAL, OBS_STATE
from vins_lerobot.envs.fetch import FetchTask, make_env


@dataclass
class EpisodeRecord:
    seed: int
    success: bool  # the goal reached at some step (the paper's metric)
    final_success: bool  # at the last step
    steps_to_success: int | None
    episode_return: float

    def to_dict(self) -> dict:
        return asdict(self)


def observation_batch(observations: list[dict]) -> dict[str, torch.Tensor]:
    """Fetch observation dicts -> the dataset's feature keys, batched."""
    return {
        OBS_STATE: torch.as_tensor(np.stack([o["observation"] for o in observations]), dtype=torch.float32),
        OBS_GOAL: torch.as_tensor(np.stack([o["desired_goal"] for o in observations]), dtype=torch.float32),
        OBS_ACHIEVED_GOAL: torch.as_tensor(np.stack([o["achieved_goal"] for o in observations]), dtype=torch.float32),
    }


def load_policy(path: str | Path):
    """A trained policy and its processors from a `pretrained_model` folder (safetensors only)."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    import vins_lerobot.policies  # noqa: F401

    config = PreTrainedConfig.from_pretrained(path)
    policy = get_policy_class(config.type).from_pretrained(path, config=config)
    preprocessor, postprocessor = make_pre_post_processors(config, pretrained_path=str(path))
    return policy, preprocessor, postprocessor


@torch.no_grad()
def run_episodes(policy, preprocessor, postprocessor, task: FetchTask, seeds: list[int], n_envs: int = 8,
                 progress=None) -> list[EpisodeRecord]:
    """Roll `policy` out once per seed, `n_envs` episodes at a time; records in the order of `seeds`."""
    envs = [make_env(task) for _ in range(min(n_envs, len(seeds)))]
    records: list[EpisodeRecord] = []
    try:
        for start in range(0, len(seeds), len(envs)):
            chunk = seeds[start:start + len(envs)]
            active = envs[: len(chunk)]
            observations = [env.reset(seed=s)[0] for env, s in zip(active, chunk, strict=True)]
            policy.reset()
            returns = np.zeros(len(chunk))
            first_success = [None] * len(chunk)
            done = False
            t = 0
            while not done:
                action = postprocessor(policy.select_action(preprocessor(observation_batch(observations))))
                action = action.cpu().numpy()
                observations = []
                for i, env in enumerate(active):
                    obs, reward, terminated, truncated, info = env.step(action[i])
                    observations.append(obs)
                    returns[i] += reward
                    if info["is_success"] and first_success[i] is None:
                        first_success[i] = t + 1
                    done = terminated or truncated
                    final = bool(info["is_success"])
                    if done:
                        records.append(EpisodeRecord(chunk[i], first_success[i] is not None, final, first_success[i],
                                                     float(returns[i])))
                t += 1
            if progress is not None:
                progress(records)
    finally:
        for env in envs:
            env.close()
    return records
