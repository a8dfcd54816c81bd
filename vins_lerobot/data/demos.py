"""The demonstration stage: scripted-expert rollouts of a Fetch or Meta-World task into a LeRobot dataset."""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

from vins_lerobot.data.features import DEFAULT_VIDEO_SIZE, demo_features
from vins_lerobot.data.rollout import rollout
from vins_lerobot.data.writer import EpisodeWriter
from vins_lerobot.disk import NoSpace, check_space, name_too_long, unwritable
from vins_lerobot.envs.tasks import get_task, make_env
from vins_lerobot.experts import make_expert
from vins_lerobot.locks import Busy, taken_over
from vins_lerobot.seeds import reset_seeds

PROVENANCE_KEY = "vins_lerobot"  # the key of our record in meta/info.json
DEFAULT_DATASETS_DIR = Path("datasets")
_VERSIONED_PACKAGES = ("lerobot_policy_vins", "lerobot", "mujoco", "gymnasium", "numpy")  # and the task family's


class DemoError(ValueError):
    """Bad arguments for make_demos, found before any work is done."""


class ExpertFailedError(RuntimeError):
    """The expert could not produce enough successful episodes within the attempt budget."""


@dataclass
class DemoConfig:
    task: str = "push"  # reach, push or pick (or a FetchX-v4 id), or metaworld/<task>-v3
    n: int = 200  # successful episodes to keep
    seed: int = 0  # draws the env.reset seeds and the action noise
    out: Path | None = None  # default: datasets/fetch_<task>_<n>[_noise<sigma>]
    overwrite: bool = False
    noise: float = 0.0  # std of gaussian noise on the executed action; the label stays clean
    video: bool = False  # also record the camera, as a LeRobot video feature (MUJOCO_GL=egl)
    video_size: int = DEFAULT_VIDEO_SIZE
    keep_failures: bool = False  # keep unsuccessful episodes too (default: drop them, as the paper does)
    max_attempts: int | None = None  # default: 2 n + 20

    def resolved_out(self) -> Path:
        if self.out is not None:  # through a link: the folder it points to is replaced, the link kept
            return Path(self.out).resolve() if os.path.islink(self.out) else Path(self.out)
        task = get_task(self.task)
        name = f"{task.family}_{task.name}_{self.n}"
        if self.noise > 0:
            name += f"_noise{self.noise:g}"
        return DEFAULT_DATASETS_DIR / name

    def attempt_budget(self) -> int:
        return self.max_attempts if self.max_attempts is not None else 2 * self.n + 20


@dataclass
class DemoReport:
    out: Path
    task: str
    env_id: str
    episodes: int
    frames: int
    attempts: int
    successes: int  # final-step successes among the attempts
    successes_any: int  # any-step successes among the attempts
    episode_seeds: list[int] = field(repr=False)

    @property
    def success_rate(self) -> float:
        return self.successes / self.attempts

    @property
    def success_rate_any(self) -> float:
        return self.successes_any / self.attempts


def validate(cfg: DemoConfig) -> None:
    """Every check that needs no simulation, so bad input fails before any work is done."""
    try:
        get_task(cfg.task)
    except ValueError as e:
        raise DemoError(f"--env: {e}") from None
    if cfg.n <= 0:
        raise DemoError(f"--n must be a positive number of episodes, got {cfg.n}")
    if cfg.seed < 0:
        raise DemoError(f"--seed: expected a whole number >= 0, got {cfg.seed}")
    if not np.isfinite(cfg.noise) or cfg.noise < 0:
        raise DemoError(f"--noise must be a standard deviation >= 0, got {cfg.noise}")
    if cfg.video_size <= 0:
        raise DemoError(f"--video_size must be positive, got {cfg.video_size}")
    if cfg.attempt_budget() < cfg.n:
        raise DemoError(f"max attempts ({cfg.attempt_budget()}) is below --n ({cfg.n})")
    out = cfg.resolved_out()
    if reason := name_too_long(out):
        raise DemoError(f"--out {out} cannot be written ({reason}); choose another --out")
    if out.exists() and not cfg.overwrite:
        raise DemoError(f"{out} already exists; pass --overwrite to replace it, or choose another --out")
    if out.exists() and not out.is_dir():
        raise DemoError(f"{out} exists and is not a dataset folder; remove it or choose another --out")
    if out.exists() and not (out / "meta" / "info.json").is_file():
        raise DemoError(f"{out} is not a LeRobot dataset (no meta/info.json): --overwrite replaces only a dataset;"
                        " move it away or choose another --out")
    if out.exists() and Path.cwd().resolve().is_relative_to(out.resolve()):
        raise DemoError(f"--out {out} is the current folder or holds it, and a dataset is replaced by renaming its"
                        " folder; run from another folder")
    if reason := unwritable(out):
        raise DemoError(f"--out {out} cannot be written ({reason}); choose another --out")


META_BYTES = 100_000  # info.json, stats.json, the tasks' and episodes' tables: 100 kB measured on a 1-episode dataset


def dataset_bytes(features: dict, frames: int) -> float:
    """A lower bound on a dataset's size on disk: 4 bytes a value of every non-video feature a frame (parquet
    barely compresses simulator floats), LeRobot's five index columns, and the meta files; videos add more."""
    import math

    values = sum(math.prod(f["shape"]) for f in features.values() if f["dtype"] != "video")
    return frames * (4 * values + 8 * 5) + META_BYTES


def package_versions(family: str) -> dict[str, str]:
    """The versions of what made a dataset: ours, LeRobot's, the simulator's and the task family's own packages."""
    from vins_lerobot.envs.tasks import FAMILIES

    versions = {}
    for name in (*_VERSIONED_PACKAGES, *getattr(FAMILIES[family], "PACKAGES", ())):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def make_demos(cfg: DemoConfig, progress: bool = True) -> DemoReport:
    """Roll the scripted expert out until `cfg.n` episodes are kept, and write them as a dataset: one run a
    dataset at a time, and what a killed run left there put right first."""
    out = cfg.resolved_out()
    try:
        with taken_over(out, "--out"):
            return _make_demos(cfg, progress)
    except Busy as e:
        raise DemoError(str(e)) from None


def _make_demos(cfg: DemoConfig, progress: bool) -> DemoReport:
    from tqdm import tqdm

    validate(cfg)
    task = get_task(cfg.task)
    out = cfg.resolved_out()
    try:
        check_space(out, dataset_bytes(demo_features(task, cfg.video_size if cfg.video else None),
                                       cfg.n * task.episode_steps), f"a dataset of {cfg.n} episode{'s' * (cfg.n != 1)}", "--out")
    except NoSpace as e:
        raise DemoError(str(e)) from None
    if cfg.video:
        os.environ.setdefault("MUJOCO_GL", "egl")  # must be set before the first render
        env = make_env(task, render_mode="rgb_array", width=cfg.video_size, height=cfg.video_size)
    else:
        env = make_env(task)
    expert = make_expert(task)
    features = demo_features(task, cfg.video_size if cfg.video else None)
    budget = cfg.attempt_budget()
    attempts = successes = successes_any = frames = 0
    kept_seeds: list[int] = []
    attempted_seeds: list[int] = []
    try:
        writer = EpisodeWriter(out, f"local/{out.name}", features, task.fps, task.instruction, overwrite=cfg.overwrite,
                               robot_type=task.robot_type)
    except FileExistsError as e:  # written meanwhile by a run that did not take the lock (an older version)
        raise DemoError(str(e)) from None
    bar = tqdm(total=cfg.n, desc=f"{task.env_id} demos", unit="ep", disable=not progress, dynamic_ncols=True)
    try:
        with writer:
            for seed in reset_seeds(cfg.seed):
                if len(kept_seeds) == cfg.n:
                    break
                if len(kept_seeds) + (budget - attempts) < cfg.n:
                    raise ExpertFailedError(
                        f"the {task.name} expert succeeded in only {len(kept_seeds)} of {attempts} attempts"
                        f" (noise {cfg.noise:g}); it cannot reach --n {cfg.n} within {budget} attempts."
                        " Lower --noise, or pass --keep_failures to keep failed episodes. Nothing was written."
                    )
                noise_rng = np.random.default_rng([seed, 1])
                episode = rollout(env, task, expert, seed, cfg.noise, noise_rng, render=cfg.video)
                attempts += 1
                attempted_seeds.append(seed)
                successes += episode.success
                successes_any += episode.success_any
                if episode.succeeded(task) or cfg.keep_failures:
                    writer.add(episode)
                    kept_seeds.append(seed)
                    frames += episode.length
                    bar.update(1)
                bar.set_postfix_str(f"expert success {successes}/{attempts}", refresh=False)
            report = DemoReport(
                out=out,
                task=task.name,
                env_id=task.env_id,
                episodes=len(kept_seeds),
                frames=frames,
                attempts=attempts,
                successes=successes,
                successes_any=successes_any,
                episode_seeds=kept_seeds,
            )
            writer.commit({PROVENANCE_KEY: provenance(cfg, expert, report, attempted_seeds)})
    finally:
        bar.close()
        env.close()
    return report


def provenance(cfg: DemoConfig, expert, report: DemoReport, attempted_seeds: list[int]) -> dict:
    config = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(cfg).items()}
    return {
        "env_id": report.env_id,
        "expert": {"name": expert.name, "version": expert.version},
        "config": config,
        "success_rate": report.success_rate,
        "success_rate_any_step": report.success_rate_any,
        "attempts": report.attempts,
        # env.reset seed of each kept episode, by episode_index; evaluation must use other seeds.
        "episode_seeds": report.episode_seeds,
        "attempted_seeds": attempted_seeds,
        "package_versions": package_versions(get_task(report.env_id).family),
    }


def dataset_seeds(root: Path) -> set[int]:
    """Every env.reset seed a dataset made by make_demos used (kept or not)."""
    from lerobot.datasets.utils import load_info

    record = load_info(Path(root)).get(PROVENANCE_KEY, {})
    return set(record.get("attempted_seeds", [])) | set(record.get("episode_seeds", []))
