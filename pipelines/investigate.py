"""Sweep the VINS choices the paper leaves open, on validation seeds, after pipelines/reproduce.py.

    python pipelines/investigate.py --datasets push_100_clean push_100_noisy --seeds 2 --trials 100
"""

import sys
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from vins_lerobot.cli import parse_config, refused


def main(argv=None) -> int:
    from vins_lerobot.study.executor import run_and_report
    from vins_lerobot.study.investigate import plan_probes, run_probe, write_report
    from vins_lerobot.study.settings import QUICK

    @dataclass
    class InvestigateCommand:
        work_dir: Path = Path("results")  # the study's folder (its datasets and runs)
        out: Path = Path("results")  # where the report goes
        datasets: list[str] = field(default_factory=lambda: ["push_100_clean", "push_100_noisy"])
        seeds: int = 2
        trials: int = 100
        steps: int = QUICK.steps
        workers: int | None = None  # local processes (default: every core)
        ray_address: str | None = None  # run the probes on this Ray cluster ('auto', or host:port)

    a = parse_config(InvestigateCommand, argv, __doc__)
    for d in a.datasets:
        if not (a.work_dir / "datasets" / f"fetch_{d}").is_dir():
            return refused(f"no study dataset fetch_{d} under {a.work_dir / 'datasets'}; run pipelines/reproduce.py first")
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
