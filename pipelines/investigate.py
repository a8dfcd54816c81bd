"""Sweep the VINS choices the paper leaves open, on validation seeds, after pipelines/reproduce.py.

    python pipelines/investigate.py --datasets push_100_clean push_100_noisy --seeds 2 --trials 100
"""

import sys
from dataclasses import asdict, replace
from pathlib import Path

from vins_lerobot.cli import ArgumentParser


def main(argv=None) -> int:
    from vins_lerobot.study.executor import run_jobs
    from vins_lerobot.study.investigate import plan_probes, run_probe, write_report
    from vins_lerobot.study.offline import QUICK, git_commit

    p = ArgumentParser(description=__doc__)
    p.add_argument("--work_dir", type=Path, default=Path("results"), help="the study's folder (its datasets and runs)")
    p.add_argument("--out", type=Path, default=Path("results"))
    p.add_argument("--datasets", nargs="+", default=["push_100_clean", "push_100_noisy"])
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--steps", type=int, default=QUICK.steps)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--ray_address", default=None)
    a = p.parse_args(argv)
    for d in a.datasets:
        if not (a.work_dir / "datasets" / f"fetch_{d}").is_dir():
            p.error(f"no study dataset fetch_{d} under {a.work_dir / 'datasets'}; run pipelines/reproduce.py first")
    profile = replace(QUICK, steps=a.steps)
    failed = 0
    for phase in plan_probes(a.work_dir, a.datasets, a.seeds, a.trials, profile):
        jobs = [j for j in phase if not j.result_path.exists()]
        for i, (job, result, error) in enumerate(run_jobs(run_probe, jobs, a.workers, a.ray_address), 1):
            if error is not None:
                failed += 1
                print(f"[{i}/{len(jobs)}] FAILED {job.dataset} {job.kind} {job.name} seed {job.seed}: {error!r}", flush=True)
            else:
                print(f"[{i}/{len(jobs)}] {job.dataset} {job.kind} {job.name} seed {job.seed}:"
                      f" {result['summary']['success_rate']:.0%}", flush=True)
    meta = f"git commit {git_commit()}, profile {asdict(profile)}, {a.trials} trials, command `python pipelines/investigate.py {' '.join(sys.argv[1:])}`"
    print(f"wrote {write_report(a.work_dir, a.out, meta)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
