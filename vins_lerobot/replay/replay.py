"""Replay a dataset's episodes, or a policy's rollouts, into one Rerun recording; value maps for vins."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from vins_lerobot.data.demos import PROVENANCE_KEY
from vins_lerobot.data.features import ACTION, OBS_IMAGE, OBS_STATE, REWARD, SUCCESS, observation_features
from vins_lerobot.data.features import observation_frames as env_frames
from vins_lerobot.envs.tasks import get_task, make_env
from vins_lerobot.eval.rollout import PolicyActor, run_episodes
from vins_lerobot.outputs import save_figure
from vins_lerobot.replay.recording import EpisodeRecorder, Frame, recording_file
from vins_lerobot.replay.value_map import (
    ValueMap,
    figure_rgb,
    render,
    value_map,
)


class ReplayError(ValueError):
    """Bad input, found before anything is written."""


@dataclass
class ValueMapRequest:
    every: int = 10  # a map at every `every`-th step, from step 0
    size: int = 48  # grid points per axis
    png_prefix: Path | None = None  # PNGs go to <prefix>_<entity>_t<step>.png
    policies: list = field(default_factory=list)  # (title, policy, preprocessor): one panel each, side by side
    demo_frames: dict | None = None  # raw demonstration observation features, drawn where they lie near the slice


def open_dataset(root: Path):
    """A LeRobot dataset made by make_demos, and its task; a clear error otherwise."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vins_lerobot.data.check import IncompleteDatasetError, dataset_env_id, require_complete_dataset

    try:
        root = require_complete_dataset(root)
        env_id = dataset_env_id(root)
    except IncompleteDatasetError as e:
        raise ReplayError(str(e)) from None
    if env_id is None:
        raise ReplayError(f"{root} was not made by pipelines/make_demos.py (no {PROVENANCE_KEY!r} record in"
                          " meta/info.json): its task is unknown")
    return LeRobotDataset(f"local/{root.name}", root=root), get_task(env_id)


def parse_episodes(spec: list[str], n_episodes: int) -> list[int]:
    """`3`, `1 4 7`, `1,4,7` or `all` -> episode indices, each checked against the dataset's range."""
    items = [s for part in spec for s in part.split(",") if s]
    if items == ["all"]:
        return list(range(n_episodes))
    episodes = []
    for item in items:
        if not item.lstrip("-").isdigit():
            raise ReplayError(f"--episode takes indices or 'all', got {item!r}")
        index = int(item)
        if not 0 <= index < n_episodes:
            raise ReplayError(f"--episode {index} is out of range: the dataset has {n_episodes} episodes"
                              f" (0 to {n_episodes - 1})")
        episodes.append(index)
    return episodes


def dataset_observations(dataset, task) -> dict[str, np.ndarray]:
    """Every frame's observation features (the task's own), as arrays."""
    table = dataset.hf_dataset.with_format("numpy")[:]
    return {k: np.asarray(table[k]) for k in observation_features(task)}


def frame_at(observations: dict[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
    return {k: v[i] for k, v in observations.items()}


def episode_frames(dataset, task, episode: int) -> list[Frame]:
    """The frames of one dataset episode, camera included when the dataset has one."""
    ep = dataset.meta.episodes[episode]
    lo, hi = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
    table = dataset.hf_dataset.with_format("numpy")[lo:hi]
    has_video = OBS_IMAGE in dataset.meta.video_keys
    frames = []
    for i in range(hi - lo):
        scene = task.scene({k: np.asarray(table[k][i]) for k in observation_features(task)})
        image = None
        if has_video:  # decoded frame: (3, H, W) floats in [0, 1]
            chw = dataset[lo + i][OBS_IMAGE]
            image = (chw.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
        frames.append(Frame(grip=scene["grip"], goal=scene["goal"], achieved=scene["achieved"],
                            action=table[ACTION][i], reward=float(np.asarray(table[REWARD][i]).reshape(-1)[0]),
                            success=bool(np.asarray(table[SUCCESS][i]).reshape(-1)[0]),
                            object=scene["object"], image=image))
    return frames


def log_value_maps(recorder: EpisodeRecorder, t: int, task, frames: dict, request: ValueMapRequest,
                   written: list[Path]) -> list[ValueMap]:
    maps = [value_map(policy, pre, task, frames, request.size, request.demo_frames, title)
            for title, policy, pre in request.policies]
    z = float(task.scene(frames)["grip"][2])
    fig = render(maps, suptitle=f"{recorder.prefix}, step {t}: V over gripper x-y at z = {z:.3f} m")
    recorder.log_image(t, "value_map", figure_rgb(fig))
    if request.png_prefix is None:
        import matplotlib.pyplot as plt

        plt.close(fig)
        return maps
    path = Path(f"{request.png_prefix}_{recorder.prefix}_t{t:03d}.png")
    save_figure(fig, path)  # closes it
    written.append(path)
    return maps


@contextlib.contextmanager
def pngs_removed_on_failure(written: list[Path]):
    """A run that fails or is interrupted leaves no value-map PNGs of its own behind (the recording neither)."""
    try:
        yield
    except BaseException:
        for path in written:
            path.unlink(missing_ok=True)
        raise


def replay_dataset(root: Path, episodes: list[str], out: Path, value_maps: ValueMapRequest | None = None) -> dict:
    """Record the given episodes of a dataset; with `value_maps`, V maps over its own states."""
    dataset, task = open_dataset(root)
    indices = parse_episodes(episodes, dataset.meta.total_episodes)
    observations = dataset_observations(dataset, task)
    if value_maps is not None and value_maps.demo_frames is None:
        value_maps.demo_frames = observations
    written: list[Path] = []
    frames_per_episode = {}
    with recording_file(out) as rec, pngs_removed_on_failure(written):
        for episode in indices:
            recorder = EpisodeRecorder(rec, f"episode_{episode}", task)
            frames = episode_frames(dataset, task, episode)
            start = int(dataset.meta.episodes[episode]["dataset_from_index"])
            for t, frame in enumerate(frames):
                recorder.log_frame(t, frame)
                if value_maps is not None and t % value_maps.every == 0:
                    log_value_maps(recorder, t, task, frame_at(observations, start + t), value_maps, written)
            frames_per_episode[recorder.prefix] = len(frames)
    return {"out": Path(out), "frames": frames_per_episode, "pngs": written, "task": task.name}


@torch.no_grad()
def vins_step(policy, batch: dict) -> tuple[torch.Tensor, dict]:
    """The induced policy's choice exactly as select_action makes it, with what it looked at."""
    c = policy.config
    s, g = policy.state(batch), policy.goal(batch)
    candidates = policy.candidates(s, g)  # (1, k, m)
    predicted, values = policy.predict_and_score(s, g, candidates)  # normalised next states and their V
    best = int(policy.choose(values)[0]) if c.searches else 0  # candidate 0 is a0: BC's own action
    return candidates[:, best], {"value_s": float(policy.value(s, g)[0]), "predicted": predicted[0],
                                 "values": values[0].numpy(), "chosen": best}


def state_unnormaliser(preprocessor):
    """raw = mean + std * normalised, for observation.state, from the policy's own normaliser."""
    from lerobot.processor import NormalizerProcessorStep

    step = next(s for s in preprocessor.steps if isinstance(s, NormalizerProcessorStep))
    stats = step.stats[OBS_STATE]
    mean = torch.as_tensor(stats["mean"], dtype=torch.float32)
    std = torch.as_tensor(stats["std"], dtype=torch.float32)
    return lambda x: mean + std * x


class SearchActor(PolicyActor):
    """The policy as run_episodes' actor, keeping what a vins search saw (vins_step) and the observation it acted
    on, for the recording."""

    def choose(self, task, envs: list, observations: list, batch: dict) -> torch.Tensor:
        self.observation = observations[0]
        if self.policy.config.type == "vins":
            chosen, self.search = vins_step(self.policy, batch)
            return chosen
        self.search = None
        return self.policy.select_action(batch)


def replay_rollouts(policy, preprocessor, postprocessor, task, seeds: list[int], out: Path,
                    value_maps: ValueMapRequest | None = None) -> dict:
    """Roll the policy out once per seed and record it; for vins also V(s) and its candidates."""
    unnormalise = state_unnormaliser(preprocessor) if policy.config.type == "vins" else None
    act = SearchActor(policy, preprocessor, postprocessor)
    written: list[Path] = []
    results = {}
    env = make_env(task)
    try:
        with recording_file(out) as rec, pngs_removed_on_failure(written):
            for seed in seeds:
                recorder = EpisodeRecorder(rec, f"rollout_seed_{seed}", task)
                counted = [0]  # the episode's steps

                def record(t, batch, chosen, steps, recorder=recorder):
                    action = postprocessor(chosen).cpu().numpy()[0]
                    frames = env_frames(task, act.observation)
                    if value_maps is not None and t % value_maps.every == 0:
                        log_value_maps(recorder, t, task, frames, value_maps, written)
                    _, reward, _, _, info = steps[0]
                    scene = task.scene(frames)
                    recorder.log_frame(t, Frame(grip=scene["grip"], goal=scene["goal"], achieved=scene["achieved"],
                                                action=action, reward=float(reward), success=task.success(info),
                                                object=scene["object"]))
                    if act.search is not None:  # observation.state comes first in the policy's state; the gripper is its first 3
                        n = frames[OBS_STATE].shape[-1]
                        grip = unnormalise(act.search["predicted"][:, :n])[:, :3].numpy()
                        recorder.log_search(t, act.search["value_s"], grip, act.search["values"], act.search["chosen"])
                    counted[0] = t + 1

                episode = run_episodes(act, task, [seed], envs=[env], on_step=record)[0]
                results[recorder.prefix] = {"frames": counted[0], "success": episode.success,
                                            "steps_to_success": episode.steps_to_success}
    finally:
        env.close()
    return {"out": Path(out), "rollouts": results, "pngs": written, "task": task.name}


def policy_title(policy, path: Path) -> str:
    c = policy.config
    if c.type != "vins":
        return f"{c.type} ({path})"
    return f"vins, {'with' if c.negative_sampling else 'without'} negative sampling"


def checkpoint_config(path: Path) -> dict:
    from vins_lerobot.checkpoints import CheckpointError, check_checkpoint

    try:
        return check_checkpoint(path)
    except CheckpointError as e:
        raise ReplayError(str(e)) from None


def require_value_function(config: dict, path: Path) -> None:
    if config.get("type") != "vins":
        raise ReplayError(f"--value_map needs a policy with a value function (type vins); {path} is a"
                          f" {config.get('type')!r} policy")


__all__ = ["ReplayError", "ValueMapRequest", "checkpoint_config", "open_dataset", "parse_episodes",
           "policy_title", "replay_dataset", "replay_rollouts", "require_value_function"]
