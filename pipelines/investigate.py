"""Sweep the VINS choices the paper leaves open, on validation seeds, after pipelines/reproduce.py.

    python pipelines/investigate.py --datasets push_100_clean push_100_noisy --seeds 2 --trials 100
"""

import sys
from dataclasses import asdict, replace
from pathlib import Path

from vins_lerobot.cli import ArgumentParser


def main(argv=None) -> int:
    from vins_lerobot.study.executor import run_and_report
    from vins_lerobot.study.investigate import plan_probes, run_probe, write_report
    from vins_lerobot.study.settings import QUICK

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
        failed += run_and_report(run_probe, jobs, a.workers, a.ray_address,
                                 lambda j: f"{j.dataset} {j.kind} {j.name} seed {j.seed}",
                                 lambda r: f"{r['summary']['success_rate']:.0%}")
    meta = f"profile {asdict(profile)}, {a.trials} trials, command `python pipelines/investigate.py {' '.join(sys.argv[1:])}`"
    print(f"wrote {write_report(a.work_dir, a.out, meta)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
