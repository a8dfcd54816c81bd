"""The whole study: datasets, training, evaluation, tables and charts, resumable.

    python pipelines/reproduce.py                     # quick profile (3 seeds x 100 trials, 3000 steps)
    python pipelines/reproduce.py --full              # the paper's protocol: 10 seeds x 2000 trials
    python pipelines/reproduce.py --ray-address auto  # spread the jobs over a Ray cluster

Finished (dataset, variant, seed) jobs are not redone; a crashed job is reported and the run exits 1.
"""

import argparse
import shlex
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

from vins_lerobot.envs.fetch import TASKS


def dataset_spec(text: str) -> tuple[str, int]:
    task, _, n = text.partition(":")
    if task not in TASKS or not n.isdigit() or int(n) <= 0:
        raise argparse.ArgumentTypeError(f"expected TASK:N with TASK in {sorted(TASKS)}, got {text!r}")
    return task, int(n)


def main(argv=None) -> int:
    from vins_lerobot.eval.study import FULL, PAPER_DATASETS, QUICK, REGIMES

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--full", action="store_true", help="10 seeds x 2000 trials, 20000 training steps")
    p.add_argument("--out", type=Path, default=Path("results"), help="tables, charts, raw results (default: results)")
    p.add_argument("--work-dir", type=Path, default=None, help="datasets, checkpoints, per-job results (default: --out)")
    p.add_argument("--datasets", type=dataset_spec, nargs="+", default=None, metavar="TASK:N",
                   help="default: reach:10 pick:100 pick:200 push:100 push:200")
    p.add_argument("--regimes", nargs="+", choices=sorted(REGIMES), default=["clean", "noisy"])
    for name in ("seeds", "trials", "oracle_trials", "k_oracle", "steps"):
        p.add_argument(f"--{name.replace('_', '-')}", type=int, default=None, help="override the profile")
    p.add_argument("--workers", type=int, default=None, help="local processes (default: every core)")
    p.add_argument("--ray-address", default=None, help="run the jobs on this Ray cluster ('auto', or host:port)")
    a = p.parse_args(argv)
    profile = FULL if a.full else QUICK
    overrides = {k: getattr(a, k) for k in ("seeds", "trials", "oracle_trials", "k_oracle", "steps")
                 if getattr(a, k) is not None}
    if any(v <= 0 for v in overrides.values()):
        p.error("--seeds, --trials, --oracle-trials, --k-oracle and --steps must be positive")
    profile = replace(profile, **overrides)
    return run_study(a, profile, a.datasets or PAPER_DATASETS)


def run_study(a, profile, datasets) -> int:
    from vins_lerobot.eval.executor import run_jobs
    from vins_lerobot.eval.study import git_commit, make_study_datasets, plan, run_job
    from vins_lerobot.eval.tables import write_tables

    work = a.work_dir or a.out
    work.mkdir(parents=True, exist_ok=True)
    a.out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    print(f"datasets under {work / 'datasets'} ...", flush=True)
    make_study_datasets(work, datasets, a.regimes)
    jobs = plan(work, datasets, a.regimes, profile)
    todo = [j for j in jobs if not j.result_path.exists()]
    print(f"{len(jobs)} jobs, {len(jobs) - len(todo)} already done; profile {asdict(profile)}", flush=True)
    failed = []
    for i, (job, result, error) in enumerate(run_jobs(run_job, todo, a.workers, a.ray_address), 1):
        if error is not None:
            failed.append((job, error))
            print(f"[{i}/{len(todo)}] FAILED {job.dataset} {job.variant} seed {job.seed}: {error!r}", flush=True)
        else:
            rates = ", ".join(f"{m} {s['success_rate']:.0%}" for m, s in result["methods"].items())
            print(f"[{i}/{len(todo)}] {job.dataset} {job.variant} seed {job.seed}: {rates}", flush=True)
    meta = {"git_commit": git_commit(), "profile": asdict(profile),
            "command": "python pipelines/reproduce.py " + " ".join(shlex.quote(x) for x in sys.argv[1:]),
            "seconds": round(time.time() - start)}
    if work != a.out:  # the tables are computed from the per-job results
        import shutil

        shutil.copytree(work / "raw", a.out / "raw", dirs_exist_ok=True)
    for path in write_tables(a.out, meta):
        print(f"wrote {path}")
    if failed:
        print(f"{len(failed)} job(s) failed; rerun the same command to retry them", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
