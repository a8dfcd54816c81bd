"""Scripted experts into a LeRobot dataset: `python pipelines/make_demos.py --env push --n 200` (Fetch) or
`--env metaworld/push-v3 --n 10` (Meta-World v3)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vins_lerobot.cli import ArgumentParser
from vins_lerobot.data.demos import (
    PROVENANCE_KEY,
    DemoConfig,
    DemoError,
    ExpertFailedError,
    make_demos,
)
from vins_lerobot.envs.fetch import TASKS

# The paper's demonstration counts: 10 for Reach, 200 for Pick and Push.
DEFAULT_SET = [("reach", 10), ("push", 200), ("pick", 200)]


def positive_int(text: str) -> int:
    value = int(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    value = float(text)
    if not value >= 0:  # also rejects nan
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def parse_args(argv=None) -> tuple[argparse.ArgumentParser, DemoConfig]:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--env", default="push", metavar="TASK",
                   help=f"a Fetch task ({', '.join(sorted(TASKS))}) or metaworld/<task>, e.g. metaworld/push-v3"
                   " (default: push)")
    p.add_argument("--n", type=positive_int, default=200, help="successful episodes to keep (default: 200)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="draws the reset seeds and the noise (default: 0)")
    p.add_argument("--out", type=Path, default=None, help="dataset folder (default: datasets/<family>_<task>_<n>[_noise<sigma>])")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --out")
    p.add_argument("--noise", type=non_negative_float, default=0.0, metavar="SIGMA",
                   help="gaussian noise std on the executed action; the clean action is the label")
    p.add_argument("--video", action="store_true", help="also record the camera as a video feature (MUJOCO_GL=egl)")
    p.add_argument("--keep_failures", action="store_true", help="keep unsuccessful episodes too")
    p.add_argument("--max_attempts", type=positive_int, default=None, help="attempt budget (default: 2 n + 20)")
    p.add_argument("--no_progress", action="store_true", help="no progress bar")
    p.add_argument("--defaults", action="store_true",
                   help="make the default datasets (" + ", ".join(f"{e} {n}" for e, n in DEFAULT_SET)
                   + ") under datasets/, skipping those already there")
    a = p.parse_args(argv)
    cfg = DemoConfig(task=a.env, n=a.n, seed=a.seed, out=a.out, overwrite=a.overwrite, noise=a.noise,
                     video=a.video, keep_failures=a.keep_failures, max_attempts=a.max_attempts)
    cfg.progress = not a.no_progress
    cfg.defaults = a.defaults
    return p, cfg


def make_default_set(progress: bool) -> int:
    """The embedded default job: the default datasets, with where they are and how good the expert was."""
    from lerobot.datasets.utils import load_info

    for env, n in DEFAULT_SET:
        cfg = DemoConfig(task=env, n=n)
        out = cfg.resolved_out()
        if out.exists():
            info = load_info(out)
            record = info.get(PROVENANCE_KEY, {})
            print(f"{record.get('env_id', env)}: already made, {info['total_episodes']} episodes;"
                  f" expert success {record.get('success_rate', float('nan')):.1%} at the last step")
            print(f"dataset: {out.resolve()}")
            continue
        print_report(make_demos(cfg, progress=progress))
    return 0


def print_report(report) -> None:
    print(
        f"{report.env_id}: kept {report.episodes} episodes ({report.frames} frames) from {report.attempts} attempts;"
        f" expert success {report.success_rate:.1%} at the last step, {report.success_rate_any:.1%} at any step"
    )
    print(f"dataset: {report.out.resolve()}")


_committed: list[Path] = []  # the file a commit writes last, once main knows it


def main(argv=None) -> int:
    parser, cfg = parse_args(argv)
    try:
        from vins_lerobot.cli import writes_to

        writes_to(Path("datasets") if cfg.defaults else cfg.resolved_out())
        if not cfg.defaults:
            _committed.append(cfg.resolved_out() / "meta" / "info.json")
        if cfg.defaults:
            return make_default_set(cfg.progress)
        print_report(make_demos(cfg, progress=cfg.progress))
    except DemoError as e:
        parser.error(str(e))
    except (ExpertFailedError, FileExistsError) as e:  # FileExistsError: another run wrote --out meanwhile
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    from vins_lerobot.cli import committed_or, run_cli

    # A kill becomes an exception, so the half-written dataset is removed on the way out (and one a SIGKILL left
    # is removed by the next run on the same --out).
    sys.exit(run_cli(main, committed_or("nothing was written at the output path", _committed, depth=2)))
