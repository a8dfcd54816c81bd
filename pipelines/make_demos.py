"""Scripted experts into a LeRobot dataset: `python pipelines/make_demos.py --env push --n 200` (Fetch) or
`--env metaworld/push-v3 --n 10` (Meta-World v3)."""

import sys
from dataclasses import dataclass
from pathlib import Path

from vins_lerobot.cli import failed, parse_config, refused
from vins_lerobot.data.demos import (
    PROVENANCE_KEY,
    DemoConfig,
    DemoError,
    ExpertFailedError,
    make_demos,
)

# The paper's demonstration counts: 10 for Reach, 200 for Pick and Push.
DEFAULT_SET = [("reach", 10), ("push", 200), ("pick", 200)]


@dataclass
class MakeDemosCommand(DemoConfig):
    defaults: bool = False  # make the default datasets (reach 10, push 200, pick 200) under datasets/, skipping those there
    progress: bool = True  # a progress bar (--no_progress: none)


def parse_args(argv=None) -> MakeDemosCommand:
    return parse_config(MakeDemosCommand, argv, __doc__, flags={"env": "task"})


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
    cfg = parse_args(argv)
    try:
        from vins_lerobot.cli import writes_to

        try:
            writes_to(Path("datasets") if cfg.defaults else cfg.resolved_out())
        except ValueError as e:  # an unknown task names no default folder
            return refused(f"--env: {e}")
        if not cfg.defaults:
            _committed.append(cfg.resolved_out() / "meta" / "info.json")
        if cfg.defaults:
            return make_default_set(cfg.progress)
        print_report(make_demos(cfg, progress=cfg.progress))
    except DemoError as e:
        return refused(str(e))
    except (ExpertFailedError, FileExistsError) as e:  # FileExistsError: another run wrote --out meanwhile
        return failed(str(e), 1)
    return 0


if __name__ == "__main__":
    from vins_lerobot.cli import committed_or, run_cli

    # A kill becomes an exception, so the half-written dataset is removed on the way out (and one a SIGKILL left
    # is removed by the next run on the same --out).
    sys.exit(run_cli(main, committed_or("nothing was written at the output path", _committed, depth=2)))
