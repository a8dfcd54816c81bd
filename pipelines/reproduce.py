"""The whole study, one subcommand a part: datasets, training, evaluation, tables and charts, resumable.

    python pipelines/reproduce.py tables                     # Tables 1-2, demo-count curves, perturbations: the
                                                             # standard profile, 5 seeds x 500 episodes (results/)
    python pipelines/reproduce.py tables --quick             # smoke test: 3 seeds x 100 episodes, 3000 steps
    python pipelines/reproduce.py tables --full              # the paper's protocol: 10 seeds x 2000 episodes
    python pipelines/reproduce.py tables --ray_address auto  # spread the jobs over a Ray cluster
    python pipelines/reproduce.py peers                      # Diffusion Policy and IQL against VINS (results/peers.md)
    python pipelines/reproduce.py curves                     # learning curves, Push 100 and Pick 100 (results/curves/)
    python pipelines/reproduce.py rl                         # VINS+RL against SAC + HER baselines (results/rl_*)
    python pipelines/reproduce.py metaworld                  # 14 Meta-World tasks (results/metaworld.md)
    python pipelines/reproduce.py foreign                    # the same data as a user would write it, no env
                                                             # (results/foreign.md)
    python pipelines/reproduce.py all                        # every part in turn

`reproduce.py PART --help` lists a part's flags. With no part, `reproduce.py` runs `tables`; the older part flags
(`--rl`, `--curves`, `--peers`, `--metaworld`) still work, with a deprecation line. Finished (dataset, variant,
seed) jobs are not redone; a crashed job is reported and the run exits 1; bad input exits 2 with one line.
"""

import argparse
import contextlib
import json
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from vins_lerobot.cli import ArgumentParser
from vins_lerobot.envs.fetch import TASKS


def dataset_spec(text: str) -> tuple[str, int]:
    task, _, n = text.partition(":")
    if task not in TASKS or not n.isdigit() or int(n) <= 0:
        raise argparse.ArgumentTypeError(f"expected TASK:N with TASK in {sorted(TASKS)}, got {text!r}")
    return task, int(n)


def parse_set(text: str) -> tuple[str, int]:
    key, sep, value = text.partition("=")
    if not sep or not value.isdigit():
        raise argparse.ArgumentTypeError(f"expected KEY=N, got {text!r}")
    return key, int(value)


@dataclass
class Part:
    """What one part of the study runs and writes; `run_part` does the rest, the same for every part."""
    label: str  # "RL " in "8 RL jobs, 0 already done" ("" for the tables)
    jobs: list
    run_job: Callable[[Any], dict]
    unfinished: Callable[[Any], bool]  # a job still to run
    make_datasets: Callable[[], None]
    write: Callable[[float], list[Path]]  # the tables and charts, from every finished job (the run's start time)
    raw: tuple[Path, Path]  # the work folder's raw results and --out's: copied over when they differ
    stale: Callable[[], str | None] = lambda: None  # why results already there cannot be mixed with this run's
    about: str = ""  # more on the "N jobs, M already done" line
    noun: str = "jobs"  # what the line counts
    tables_only: bool = False
    describe: Callable[[Any], str] = lambda j: f"{j.dataset} {j.variant} seed {j.seed}"
    report: Callable[[dict], str] = lambda r: ", ".join(f"{m} {s['success_rate']:.0%}" for m, s in r["methods"].items())


def run_part(a, p, part: Part) -> int:
    """Refuse stale results, make the datasets, run the unfinished jobs (local pool or Ray), write the results,
    report failures: exit 0, 1 when a job failed (rerunning retries it), 2 with one line for bad input."""
    import shutil

    from vins_lerobot.study.executor import run_and_report

    if stale := part.stale():  # read under the part's lock
        p.error(stale)
    if a.workers is not None and a.workers < 1:  # evaluate.py's rule: a count of processes, or none for every core
        p.error(f"--workers must be >= 1 (leave it out for every core), got {a.workers}")
    if a.ray_address and not part.tables_only:  # connect before any dataset is made
        try:
            host, sep, port = a.ray_address.removeprefix("ray://").rpartition(":")
            if sep and port.isdigit():  # Ray itself waits minutes on a dead address: a plain connect says at once
                import socket

                socket.create_connection((host, int(port)), timeout=10).close()
            import ray

            ray.init(address=a.ray_address, ignore_reinit_error=True, log_to_driver=False)
        except Exception as e:  # Ray raises ConnectionError, ValueError or its own, by cause
            reason = (str(e).strip().splitlines() or [type(e).__name__])[0]
            p.error(f"--ray_address {a.ray_address}: cannot connect to a Ray cluster there ({reason}); start one"
                    " (`ray start --head`) or leave the flag out to run on this machine's cores")
    start = time.time()
    unfinished = [j for j in part.jobs if part.unfinished(j)]
    todo = [] if part.tables_only else unfinished
    if todo:
        part.make_datasets()
    print(f"{len(part.jobs)} {part.label}{part.noun}, {len(part.jobs) - len(unfinished)} already done{part.about}"
          + ("; writing the tables only" if part.tables_only else ""), flush=True)
    failed = run_and_report(part.run_job, todo, a.workers, a.ray_address, part.describe, part.report)
    src, dst = part.raw
    if src.resolve() != dst.resolve() and src.is_dir():  # the tables are computed from the per-job results
        shutil.copytree(src, dst, dirs_exist_ok=True)
    for path in part.write(start):
        print(f"wrote {path}")
    if failed:
        print(f"{failed} {part.label}job(s) failed; rerun the same command to retry them", file=sys.stderr)
        return 1
    return 0


def stale_line(stale: list, what: str) -> str | None:
    """The refusal for results made otherwise (`what` they are) already in the way, or None."""
    if not stale:
        return None
    more = f" (and {len(stale) - 1} more)" if len(stale) > 1 else ""
    return f"{stale[0]}{more} holds {what}; move them away or pick another --out / --work_dir"


def command_line() -> str:
    return "python pipelines/reproduce.py " + " ".join(shlex.quote(x) for x in sys.argv[1:])


def rl_part(a, p) -> Part:
    from vins_lerobot.study.jobs import git_commit
    from vins_lerobot.study.rl import (
        BUDGET,
        RL_EXTRA_KEYS,
        RL_METHODS,
        make_rl_datasets,
        plan_rl,
        rl_tasks,
        run_rl_job,
        stale_results,
        write_rl_results,
    )

    if a.rl_budget:  # the study this machine can run: what the flags leave unset
        for name, value in BUDGET.items():
            if getattr(a, name) is None:
                setattr(a, name, value)
    a.rl_env_steps = 100_000 if a.rl_env_steps is None else a.rl_env_steps
    seeds = 5 if a.seeds is None else a.seeds  # an explicit 0 is refused below, never replaced
    baseline_seeds = min(seeds, 3) if a.rl_baseline_seeds is None else a.rl_baseline_seeds
    if min(seeds, baseline_seeds, a.rl_env_steps, a.rl_eval_freq, a.rl_eval_episodes, a.rl_demos) <= 0:
        p.error("--seeds, --rl_baseline_seeds, --rl_env_steps, --rl_eval_freq, --rl_eval_episodes and --rl_demos"
                " must be positive")
    unknown = sorted(set(a.rl_methods or []) - set(RL_METHODS.values()))
    if unknown:
        p.error(f"unknown --rl_methods {unknown}; choose from {sorted(RL_METHODS.values())}")
    work = a.work_dir or a.out
    default_steps = 300_000 if a.rl_env_steps == 100_000 and not a.rl_budget else a.rl_env_steps  # the SAC rows: 3e5
    baseline_steps = default_steps if a.rl_baseline_env_steps is None else a.rl_baseline_env_steps
    if baseline_steps < a.rl_env_steps:
        p.error(f"--rl_baseline_env_steps ({baseline_steps}) must be at least --rl_env_steps ({a.rl_env_steps}): the SAC"
                " rows are compared with VINS+RL's up to there")
    unknown = sorted({k for k, _ in a.rl_extra} - set(RL_EXTRA_KEYS))
    if unknown:
        p.error(f"unknown --rl_set key {unknown[0]!r}; choose from {', '.join(RL_EXTRA_KEYS)}")
    try:
        tasks = rl_tasks(a.rl_tasks)
    except ValueError as e:
        p.error(str(e))
    jobs = plan_rl(work, seeds, a.rl_env_steps, a.rl_eval_freq, a.rl_eval_episodes, a.rl_demos, dict(a.rl_extra),
                   a.rl_methods, baseline_seeds, baseline_steps, tasks)
    meta = (f"written at git commit {git_commit()} by `{command_line()}` from every result in {a.out / 'rl' / 'raw'}"
            f" (the seeds column counts them); {a.rl_eval_episodes} evaluation episodes per point")
    return Part("RL ", jobs, run_rl_job, lambda j: not j.result_path.exists(),
                lambda: make_rl_datasets(jobs),
                lambda start: write_rl_results(a.out, a.out, meta), (work / "rl" / "raw", a.out / "rl" / "raw"),
                stale=lambda: stale_line(stale_results(jobs), "VINS+RL results made with other options than their"
                                                            " method's (VINS_RL_VARIANTS in vins_lerobot/study/rl.py)"
                                                            " or from another offline start than its study's vins"
                                                            " checkpoint"),
                describe=lambda j: f"{j.task} {j.method} seed {j.seed}", tables_only=a.tables_only,
                report=lambda r: f"{r['curve'][0]['success_rate']:.0%} -> {r['curve'][-1]['success_rate']:.0%} at"
                                 f" {r['curve'][-1]['env_steps']} env steps")


def curves_part(a, p) -> Part:
    from vins_lerobot.study.curves import (
        CURVE_DATASETS,
        CURVE_METHODS,
        DEFAULT_CURVE_METHODS,
        plan_curves,
        run_curve_job,
        write_curves,
    )
    from vins_lerobot.study.jobs import git_commit, make_study_datasets

    methods = a.curve_methods or DEFAULT_CURVE_METHODS
    unknown = sorted(set(methods) - set(CURVE_METHODS))
    if unknown:
        p.error(f"unknown --curve_methods {unknown}; choose from {sorted(CURVE_METHODS)}")
    seeds, steps, freq, episodes = [default if value is None else value for value, default in
                                    ((a.seeds, 2), (a.steps, 50_000), (a.eval_freq, 5000), (a.eval_episodes, 100))]
    if min(seeds, steps, freq, episodes) <= 0:
        p.error("--seeds, --steps, --eval_freq and --eval_episodes must be positive")
    datasets = a.datasets or CURVE_DATASETS
    work, out = (a.work_dir or a.out) / "curves", a.out / "curves"
    jobs = plan_curves(work, methods, seeds, datasets, a.regimes, steps=steps, eval_freq=freq, episodes=episodes)
    header = (f"# Learning curves\n\nWritten by `{command_line()}` at git commit {git_commit()} from every result"
              f" under {work / 'raw'}.")
    return Part("learning-curve ", jobs, run_curve_job, lambda j: not j.result_path.exists(),
                lambda: make_study_datasets(work, datasets, a.regimes), lambda start: write_curves(out, out, header),
                (work / "raw", out / "raw"), describe=lambda j: f"{j.dataset} {j.method} seed {j.seed}",
                report=lambda r: "validation success " + ", ".join(f"{row['success_rate']:.0%}" for row in r["curve"]))


def peers_part(a, p, profile, seeds: int) -> Part:
    from vins_lerobot.study.jobs import (
        git_commit,
        make_study_datasets,
        missing_methods,
        missing_peer_packages,
        plan_peers,
        run_job,
        stale_results,
    )
    from vins_lerobot.study.settings import PEER_DATASETS, PEER_VARIANTS
    from vins_lerobot.study.tables import write_peers

    peers = a.peer_methods or list(PEER_VARIANTS)
    unknown = sorted(set(peers) - set(PEER_VARIANTS))
    if unknown:
        p.error(f"unknown --peer_methods {unknown}; choose from {sorted(PEER_VARIANTS)}")
    missing = missing_peer_packages(peers)
    if missing:
        p.error(missing[0])
    if seeds < 2:
        p.error(f"--seeds {seeds}: a 95% interval over training seeds needs at least 2")
    work = a.work_dir or a.out
    datasets = a.datasets or PEER_DATASETS
    jobs = plan_peers(work, datasets, a.regimes, profile, seeds, peers)
    meta = {"git_commit": git_commit(), "profile": asdict(profile), "peer_seeds": seeds, "command": command_line()}
    return Part("", jobs, run_job, missing_methods, lambda: make_study_datasets(work, datasets, a.regimes),
                lambda start: write_peers(a.out, meta), (work / "raw", a.out / "raw"),
                stale=lambda: stale_line(stale_results(jobs), f"results of another profile than {asdict(profile)}"),
                noun="jobs (the peers' and the BC and VINS ones they are compared with)",
                about=f"; profile {asdict(profile)}", tables_only=a.tables_only)


PROFILE_FLAGS = ("seeds", "trials", "oracle_trials", "k_oracle", "steps", "eval_freq", "eval_episodes", "perturb_demos", "perturb_seeds",
                 "perturb_trials", "demo_seeds", "demo_trials")


def flag_specs() -> dict[str, tuple[tuple, dict]]:
    """Every flag of every part, defined once: name -> (argparse names, argparse options)."""
    from vins_lerobot.study.settings import REGIMES

    specs = {
        "out": (("--out",), dict(type=Path, default=None,
                                 help="tables, charts, raw results (default: results; with --quick, results/quick)")),
        "work_dir": (("--work_dir",), dict(type=Path, default=None,
                                           help="datasets, checkpoints, per-job results (default: --out)")),
        "workers": (("--workers",), dict(type=int, default=None, help="local processes (default: every core)")),
        "ray_address": (("--ray_address",), dict(default=None,
                                                 help="run the jobs on this Ray cluster ('auto', or host:port)")),
        "quick": (("--quick",), dict(action="store_true",
                                     help="smoke test: 3 seeds x 100 episodes, 3000 steps, last checkpoint")),
        "full": (("--full",), dict(action="store_true", help="10 seeds x 2000 episodes")),
        "datasets": (("--datasets",), dict(type=dataset_spec, nargs="+", default=None, metavar="TASK:N",
                                           help="Fetch datasets (default: the part's)")),
        "regimes": (("--regimes",), dict(nargs="+", choices=sorted(REGIMES), default=["clean", "noisy"])),
        "demo_counts": (("--demo_counts",), dict(type=int, nargs="*", default=None, metavar="N",
                                                 help="the demo-count curves' extra points (default 10 25 50; none:"
                                                      " no curves)")),
        "variants": (("--variants",), dict(nargs="+", default=None, metavar="VARIANT",
                                           help="train and evaluate only these (bc vins vins_no_ns; default: all);"
                                                " the others' finished results stay in the tables")),
        "tables_only": (("--tables_only",), dict(action="store_true",
                                                 help="rewrite the tables and figures from the finished jobs, running"
                                                      " none")),
        "rl_demos": (("--rl_demos",), dict(type=int, default=100, help="demonstrations per Fetch task the agents start"
                                                                      " from (a Meta-World task: its study's 10)")),
        "rl_tasks": (("--rl_tasks",), dict(nargs="+", default=None, metavar="TASK",
                                           help="Fetch tasks and metaworld/<task> ones (default: push pick)")),
        "rl_env_steps": (("--rl_env_steps",), dict(type=int, default=None, help="default: 100,000")),
        "rl_budget": (("--rl_budget",), dict(action="store_true",
                                             help="the study at this machine's budget: Push and metaworld/reach-v3,"
                                                  " 3 seeds x 30,000 env steps, VINS+RL from the default and its"
                                                  " ablations, the paper's Algorithm 3 and the RLPD-style peer"
                                                  " (flags given override it)")),
        "rl_eval_freq": (("--rl_eval_freq",), dict(type=int, default=10_000)),
        "rl_eval_episodes": (("--rl_eval_episodes",), dict(type=int, default=200)),
        "rl_methods": (("--rl_methods",), dict(nargs="+", default=None, metavar="METHOD",
                                               help="a subset of RL_METHODS' names (vins_lerobot/study/rl.py:"
                                                    " vins_rl, vins_rl_own_successes, ..., sac_her, rlpd; default:"
                                                    " all; an unknown one is refused with the list)")),
        "rl_baseline_env_steps": (("--rl_baseline_env_steps",), dict(
            type=int, default=None, help="env steps of the SAC rows (default: 300,000 with the default --rl_env_steps,"
                                         " else --rl_env_steps)")),
        "rl_baseline_seeds": (("--rl_baseline_seeds",), dict(type=int, default=None,
                                                             help="seeds of the SAC rows (default: 3, or --seeds if fewer)")),
        "rl_extra": (("--rl_set",), dict(dest="rl_extra", type=parse_set, action="append", default=[], metavar="KEY=N",
                                         help="smaller RL stages: n_collect, n_inner, n_envs, batch_size, bc_steps,"
                                              " learning_starts, offline_steps; rlpd's num_critics, utd_ratio,"
                                              " update_every")),
        "curve_methods": (("--curve_methods",), dict(nargs="+", default=None, metavar="METHOD",
                                                     help="default: bc vins (vins_lerobot/study/curves.py lists the"
                                                          " others)")),
        "peer_methods": (("--peer_methods",), dict(nargs="+", default=None, metavar="PEER",
                                                   help="default: diffusion iql")),
        "metaworld_tasks": (("--metaworld_tasks",), dict(nargs="+", default=None, metavar="TASK",
                                                         help="default: MT10's ten and assembly-v3 hand-insert-v3"
                                                              " pick-out-of-hole-v3 push-back-v3")),
    }
    for name in PROFILE_FLAGS:
        specs[name] = ((f"--{name}",), dict(type=int, default=None, help="override the part's profile"))
    return specs


SHARED_FLAGS = ("out", "work_dir", "workers", "ray_address")
PARTS = {  # subcommand -> (what it runs, the flags it reads besides the shared ones)
    "tables": ("Tables 1-2, the demo-count curves and the perturbations (the standard profile: 5 seeds x 500"
               " episodes; results/table1.md ...)",
               ("quick", "full", "datasets", "regimes", "demo_counts", "variants", "tables_only", *PROFILE_FLAGS)),
    "peers": ("LeRobot's Diffusion Policy and IQL (torchrl) against VINS and BC on Push 100, Pick 100 and Pick 25"
              " (--seeds default 3; results/peers.md)",
              ("peer_methods", "quick", "full", "datasets", "regimes", "tables_only", *PROFILE_FLAGS)),
    "curves": ("learning curves (validation success, V's bias), Push 100 and Pick 100 (--seeds 2, --steps 50000;"
               " results/curves/)",
               ("seeds", "steps", "eval_freq", "eval_episodes", "datasets", "regimes", "curve_methods")),
    "rl": ("VINS+RL against SAC + HER baselines and an RLPD-style peer, Push and Pick (--rl_tasks), clean"
           " demonstrations (--seeds 5, --rl_baseline_seeds 3, 200 evaluation episodes every 10,000 env steps;"
           " results/rl_*)",
           ("seeds", "rl_budget", "rl_tasks", "tables_only", "rl_demos", "rl_env_steps", "rl_eval_freq", "rl_eval_episodes", "rl_methods",
            "rl_baseline_seeds", "rl_baseline_env_steps", "rl_extra")),
    "metaworld": ("BC, VINS and VINS w/o NS on 14 Meta-World tasks from 10 demonstrations a task (--seeds 3, --trials"
                  " 50, --steps 5000, --eval_freq 2500, --eval_episodes 10; results/metaworld.md)",
                  ("metaworld_tasks", "regimes", "tables_only", "seeds", "trials", "steps", "eval_freq",
                   "eval_episodes")),
    "foreign": ("BC and VINS with no policy flags and no env on the Meta-World demonstrations saved as a user would"
                " write them (generic names, stopping at success; --seeds 3, --trials 50, --steps 5000;"
                " results/foreign.md)",
                ("metaworld_tasks", "regimes", "tables_only", "seeds", "trials", "steps")),
    "all": ("every part above in turn, each with its defaults", ()),
}
LEGACY_FLAGS = {"--rl": "rl", "--curves": "curves", "--peers": "peers", "--metaworld": "metaworld"}


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    p = ArgumentParser(description=__doc__, prog="reproduce.py")
    sub = p.add_subparsers(dest="part", metavar="{" + ",".join(PARTS) + "}")
    specs = flag_specs()
    parts = {}
    for part, (summary, flags) in PARTS.items():
        sp = sub.add_parser(part, help=summary, description=summary, prog=f"reproduce.py {part}")
        group = sp.add_mutually_exclusive_group() if "quick" in flags else None
        for name in (*SHARED_FLAGS, *flags):
            names, options = specs[name]
            (group if name in ("quick", "full") else sp).add_argument(*names, **options)
        parts[part] = sp
    return p, parts


def with_subcommand(argv: list[str]) -> list[str]:
    """The subcommand form of an argument list; the older part flags (`--rl`, `--curves`, `--peers`, `--metaworld`)
    still work, with a deprecation line, and no part at all is `tables` (the standard study)."""
    if argv and (argv[0] in PARTS or argv[0] in ("-h", "--help")):
        return argv
    named = [i for i, token in enumerate(argv) if token in PARTS]
    if named:  # the part after a shared flag (`--out results rl`): the subcommand comes first
        return [argv[named[0]], *argv[:named[0]], *argv[named[0] + 1:]]
    legacy = [a for a in argv if a in LEGACY_FLAGS]
    if not legacy:
        return ["tables", *argv]
    part = LEGACY_FLAGS[legacy[0]]
    print(f"reproduce.py: {legacy[0]} is deprecated and will be removed; run `reproduce.py {part}`", file=sys.stderr)
    rest = list(argv)
    rest.remove(legacy[0])
    return [part, *rest]


def refuse_unknown(parser: argparse.ArgumentParser, part: str, unknown: list[str]) -> None:
    """A flag of another part is an error naming the part it belongs to, never silently ignored."""
    specs = flag_specs()
    readers: dict[str, list[str]] = {}
    for name, (_, flags) in PARTS.items():
        for flag in flags:
            readers.setdefault(specs[flag][0][0], []).append(name)
    for token in unknown:
        flag = token.split("=", 1)[0]
        if flag in LEGACY_FLAGS:
            parser.error(f"{flag} has no effect with `reproduce.py {part}`: run one part at a time")
        if flag in readers:
            parser.error(f"{flag} has no effect with `reproduce.py {part}` (only {', '.join(readers[flag])} read it);"
                         " drop it")
    parser.error(f"unrecognized arguments: {' '.join(unknown)}")


def main(argv=None) -> int:
    p, parts = build_parser()
    argv = with_subcommand(list(sys.argv[1:] if argv is None else argv))
    a, unknown = p.parse_known_args(argv)
    part = a.part
    sub = parts[part]
    if unknown:
        refuse_unknown(sub, part, unknown)
    if part == "all":
        return max(main([name, *argv[1:]]) for name in PARTS if name != "all")
    if a.out is None:
        a.out = Path("results") / "quick" if getattr(a, "quick", False) else Path("results")
    from vins_lerobot.locks import Busy, exclusive

    planned = part_of(a, sub, part)  # bad input is refused before anything is written
    try:  # one run a part and --out at a time (each job also locks its own folder)
        with exclusive(a.out / part, "--out", what=f"`reproduce.py {part}`'s results under {a.out}"), (
                exclusive(a.work_dir / part, "--work_dir", what=f"`reproduce.py {part}`'s work under {a.work_dir}")
                if a.work_dir is not None and Path(a.work_dir).resolve() != Path(a.out).resolve()
                else contextlib.nullcontext()):
            return run_part(a, sub, planned)
    except Busy as e:
        sub.error(str(e))


def part_of(a, sub, part: str) -> Part:
    if part == "curves":
        return curves_part(a, sub)
    if part == "rl":
        return rl_part(a, sub)
    if part == "metaworld":
        return metaworld_part(a, sub)
    if part == "foreign":
        return foreign_part(a, sub)
    return tables_or_peers_part(a, sub, part)


def foreign_part(a, p) -> Part:
    from vins_lerobot.study.foreign import (
        FOREIGN_STEPS,
        make_foreign_datasets,
        plan_foreign,
        run_foreign_job,
        stale_foreign_results,
        write_foreign,
    )
    from vins_lerobot.study.jobs import git_commit
    from vins_lerobot.study.settings import REGIMES

    tasks = metaworld_tasks(a, p)
    seeds = 3 if a.seeds is None else a.seeds
    trials = 50 if a.trials is None else a.trials
    steps = FOREIGN_STEPS if a.steps is None else a.steps
    if seeds < 2 or trials < 1:
        p.error(f"--seeds {seeds} --trials {trials}: a 95% interval over training seeds needs --seeds >= 2 and"
                " --trials >= 1")
    if steps < 1:
        p.error(f"--steps must be positive, got {steps}")
    work, out = (a.work_dir or a.out), a.out
    jobs = plan_foreign(work / "foreign", work / "metaworld", tasks, a.regimes, seeds, trials, steps)
    # The table covers every task and regime with results, whichever this run ran.
    shown_tasks, shown_regimes = study_tasks_and(tasks), tuple(REGIMES)
    whole_plan = plan_foreign(work / "foreign", work / "metaworld", shown_tasks, list(shown_regimes), seeds, trials,
                              steps)

    def write(start: float) -> list[Path]:
        finished = [json.loads(j.result_path.read_text()) for j in whole_plan if j.result_path.exists()]
        core_hours = sum(sum(r["seconds"].values()) for r in finished) / 3600
        header = ("# A dataset written by someone else: BC and VINS with no policy flags and no env\n\nWritten by"
                  f" `{command_line()}` at git commit {git_commit()} from the {len(finished)} of {len(whole_plan)}"
                  f" planned jobs finished under {work / 'foreign' / 'raw'} ({core_hours:.1f} core-hours by the jobs' own"
                  " timings). The Meta-World study's 10 demonstrations a task (seed 0, clean and `--noise 0.2`)"
                  " re-saved with `LeRobotDataset.create`: one `observation.state` without names (the env's state"
                  " features concatenated), the action label, no robot type, no reward or success column, each"
                  " episode cut at its first success. `bc` and `vins` train on it with no policy flags for"
                  f" {jobs[0].steps} steps (the last checkpoint: no env is known, so nothing validates), {seeds}"
                  f" training seeds x {trials} evaluation episodes of 500 steps on the Meta-World study's evaluation"
                  " seeds.")
        return write_foreign(work / "foreign", out, header, shown_tasks, shown_regimes)

    return Part("foreign-dataset ", jobs, run_foreign_job, lambda j: not j.result_path.exists(),
                lambda: make_foreign_datasets(jobs), write, (work / "foreign" / "raw", out / "foreign" / "raw"),
                stale=lambda: stale_line(stale_foreign_results(whole_plan), "results of other --trials or --steps"),
                tables_only=a.tables_only,
                report=lambda r: ", ".join(f"{m} {s['success_rate']:.0%}" for m, s in r["methods"].items())
                + (" (the search)" if r.get("search", {}).get("search_chosen") else ""))


def metaworld_tasks(a, p) -> list[str]:
    """--metaworld_tasks, each a Meta-World v3 task (the study's 14 by default)."""
    from vins_lerobot.envs.metaworld import task_names
    from vins_lerobot.study.metaworld import METAWORLD_TASKS

    tasks = a.metaworld_tasks or METAWORLD_TASKS
    unknown = sorted(set(tasks) - set(task_names()))
    if unknown:
        p.error(f"unknown --metaworld_tasks {unknown}: name Meta-World v3 tasks such as push-v3 (vins_lerobot/envs/"
                "metaworld.py: task_names() lists them)")
    return tasks


def study_tasks_and(tasks: list[str]) -> list[str]:
    """The study's 14 tasks, then any other of `tasks`: what a Meta-World table shows where results exist."""
    from vins_lerobot.study.metaworld import METAWORLD_TASKS

    return list(dict.fromkeys([*METAWORLD_TASKS, *tasks]))


def tables_or_peers_part(a, p, part: str) -> Part:
    from vins_lerobot.study.settings import PAPER_DATASETS, PROFILES

    profile = PROFILES["full" if a.full else "quick" if a.quick else "standard"]
    peer_seeds = None
    if part == "peers":  # the peers' own seed count: the profile, shared with the study's BC and VINS jobs, keeps its own
        from vins_lerobot.study.settings import PEER_SEEDS

        peer_seeds, a.seeds = (PEER_SEEDS if a.seeds is None else a.seeds), None
    overrides = {k: getattr(a, k) for k in PROFILE_FLAGS if getattr(a, k) is not None}
    if getattr(a, "demo_counts", None) is not None:
        overrides["demo_counts"] = tuple(a.demo_counts)
    profile = replace(profile, **overrides)
    if "perturb_seeds" not in overrides:  # the first seeds are the perturbed ones: never more than there are
        profile = replace(profile, perturb_seeds=min(profile.perturb_seeds, profile.seeds))
    try:
        profile.check()
    except ValueError as e:
        p.error(str(e))
    if part == "peers":
        return peers_part(a, p, profile, peer_seeds)
    from vins_lerobot.study.settings import VARIANTS

    if unknown := sorted(set(getattr(a, "variants", None) or []) - set(VARIANTS)):
        p.error(f"unknown --variants {unknown}; choose from {sorted(VARIANTS)}")
    return tables_part(a, profile, a.datasets or PAPER_DATASETS)


def tables_part(a, profile, datasets) -> Part:
    from vins_lerobot.study.jobs import (
        demo_curve_datasets,
        git_commit,
        make_study_datasets,
        missing_methods,
        plan,
        run_job,
        stale_results,
        unfinished,
    )
    from vins_lerobot.study.settings import PAPER_DATASETS, REGIMES
    from vins_lerobot.study.tables import time_shares, write_tables

    work = a.work_dir or a.out
    jobs = plan(work, datasets, a.regimes, profile)
    if getattr(a, "variants", None) is not None:
        jobs = [j for j in jobs if j.variant in a.variants or j.variant == "expert"]
    everywhere = jobs + (plan(a.out, datasets, a.regimes, profile) if work != a.out else [])

    def make_datasets() -> None:
        print(f"datasets under {work / 'datasets'} ...", flush=True)
        make_study_datasets(work, datasets + demo_curve_datasets(datasets, profile), a.regimes)

    whole_plan = plan(a.out, PAPER_DATASETS, sorted(REGIMES), profile)  # what the tables, complete, are made of

    def write(start: float) -> list[Path]:
        meta = {"git_commit": git_commit(), "profile": asdict(profile), "command": command_line(),
                "seconds": round(time.time() - start), "planned": len(whole_plan),
                "finished": sum(not missing_methods(j) for j in whole_plan)}  # all missing where none is written
        paths = write_tables(a.out, meta)
        print_time_shares(time_shares([json.loads(j.result_path.read_text()) for j in jobs
                                       if j.result_path.exists()]), time.time() - start)
        return paths

    return Part("", jobs, run_job, unfinished, make_datasets, write, (work / "raw", a.out / "raw"),
                stale=lambda: stale_line(stale_results(everywhere),
                                         f"results of another profile than {asdict(profile)}"),
                about=f"; profile {asdict(profile)}",
                tables_only=a.tables_only)


def metaworld_part(a, p) -> Part:
    from vins_lerobot.study.jobs import (
        finished_result,
        git_commit,
        make_study_datasets,
        run_job,
        stale_results,
        unfinished,
    )
    from vins_lerobot.study.metaworld import (
        METAWORLD_DEMOS,
        METAWORLD_PROFILE,
        plan_metaworld,
        write_metaworld,
    )
    from vins_lerobot.study.settings import REGIMES
    from vins_lerobot.study.tables import time_shares

    tasks = metaworld_tasks(a, p)
    overrides = {k: getattr(a, k) for k in ("seeds", "trials", "steps", "eval_freq", "eval_episodes")
                 if getattr(a, k) is not None}
    profile = replace(METAWORLD_PROFILE, **overrides)
    try:
        profile.check()
    except ValueError as e:
        p.error(str(e))
    work, out = (a.work_dir or a.out) / "metaworld", a.out / "metaworld"
    jobs = plan_metaworld(work, tasks, a.regimes, profile)
    # The table covers every task and regime with results, whichever this run ran.
    shown_tasks, shown_regimes = study_tasks_and(tasks), tuple(REGIMES)
    whole_plan = plan_metaworld(work, shown_tasks, list(shown_regimes), profile)

    def make_datasets() -> None:
        print(f"datasets under {work / 'datasets'} ...", flush=True)
        make_study_datasets(work, [(f"metaworld/{t}", METAWORLD_DEMOS) for t in tasks], a.regimes)

    def write(start: float) -> list[Path]:
        finished = [r for r in map(finished_result, whole_plan) if r is not None]
        core_hours = sum(sum(r["seconds"].values()) for r in finished) / 3600
        header = (f"# Meta-World: BC vs VINS from {METAWORLD_DEMOS} demonstrations a task\n\nWritten by"
                  f" `{command_line()}` at git commit {git_commit()} from the {len(finished)} of {len(whole_plan)} planned"
                  f" jobs finished under {work / 'raw'} ({core_hours:.1f} core-hours by the jobs' own timings)."
                  f" Profile: {profile.seeds} training seeds x {profile.trials} evaluation episodes of 500 steps (each"
                  " episode one of the task's goals, drawn by its seed; disjoint from the demonstrations'),"
                  f" {profile.steps} training steps with the stopping rule validating every {profile.eval_freq} steps"
                  f" on {profile.eval_episodes} episodes. Scripted demonstrations act for all 500 steps (past"
                  " success); one that never reaches the goal is dropped and counted.")
        paths = write_metaworld(out, a.out, header, shown_tasks, shown_regimes)
        print_time_shares(time_shares(finished), time.time() - start)
        return paths

    return Part("Meta-World ", jobs, run_job, unfinished, make_datasets, write, (work / "raw", out / "raw"),
                stale=lambda: stale_line(stale_results(jobs), f"results of another profile than {asdict(profile)}"),
                about=f"; profile {asdict(profile)}", tables_only=a.tables_only)


def print_time_shares(seconds: dict[str, float], wall: float) -> None:
    """Each part's share of the work (core-seconds summed over every finished job, this run or earlier)."""
    total = sum(seconds.values())
    if total <= 0:
        return
    parts = ", ".join(f"{part} {s / 3600:.2f} h ({s / total:.0%})" for part, s in seconds.items())
    print(f"work by part, one core each: {parts}; {total / 3600:.2f} core-hours in all; this run's wall time"
          f" {wall / 3600:.2f} h")


if __name__ == "__main__":
    from vins_lerobot.cli import run_cli

    sys.exit(run_cli(main, "finished jobs are kept; rerun the same command to continue"))
