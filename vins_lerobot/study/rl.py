"""The RL comparison behind `pipelines/reproduce.py rl`: VINS+RL against SAC + HER baselines on Push and
PickAndPlace, the same evaluation seeds for every method, several seeds, through the study's executor."""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from vins_lerobot.atomic import write_json, write_text
from vins_lerobot.outputs import save_figure
from vins_lerobot.study.jobs import Job, dataset_path, train_policy
from vins_lerobot.study.markdown import markdown_table
from vins_lerobot.study.settings import QUICK, STANDARD, Profile

RL_TASKS = ("push", "pick")  # the default; any Fetch task or metaworld/<task> may be named (--rl_tasks)
RL_DEMOS, RL_REGIME = 100, "clean"  # the study's dataset the agents start from (demonstrations, regime)
# The SAC + HER rows relabel goals, which only Fetch's goal-conditioned tasks have.
GOAL_RELABELLING_METHODS = ("sac_her", "sac_her_demos")
RL_METHODS = {"VINS+RL": "vins_rl", "VINS+RL + BC self-imitation": "vins_rl_self_imitation",
              "VINS+RL + HER goal relabelling": "vins_rl_her", "VINS+RL, V frozen (M learns)": "vins_rl_model_only",
              "VINS+RL, the paper's Algorithm 3": "vins_rl_paper",
              "VINS+RL, self-imitation of BC's own successes": "vins_rl_own_successes",
              "VINS+RL, self-imitation w/o exploration noise": "vins_rl_own_successes_no_noise",
              "VINS+RL, BC trained on the demonstrations alone": "vins_rl_bc_on_demos",
              "VINS+RL from the default, V frozen (M learns)": "vins_rl_default_frozen",
              "VINS+RL from the default, M learns as V scores it": "vins_rl_value_aware_model",
              "SAC + HER": "sac_her",
              "SAC + HER + demos + BC": "sac_her_demos", "RLPD-style SAC (LeRobot)": "rlpd"}
RLPD_EXTRA = ("learning_starts", "batch_size", "num_critics", "utd_ratio", "update_every")  # --rl_set keys it reads
CHECKPOINT_STEPS = (10_000, 20_000, 30_000, 50_000, 100_000)  # the table's columns, those some run reached
LONG_RUN_STEPS = (300_000,)  # the SAC rows' own end, a column once some run gets there
# The study's VINS+RL (docs/rl.md, "The study's variant"): search around BC (around a = 0 starts from the weak w/o-BC
# policy here), bootstrap past the time limit (gamma 0.98), keep L_ns on the demonstration states anchored to
# V_target, and clip the targets to [-1/(1-gamma), 0] as HER does: with TD alone success fell towards BC's
# level; unclipped, the NS and TD targets chased each other down (V on the demos -148 by 1e5 env steps on
# Push); anchored to the demos' return instead, success fell 17 points in the first 5,000 env steps.
VINS_RL_OPTIONS = {"around_bc": True, "ns_mu": 1.0, "ns_anchor": "target", "gamma": 0.98, "bootstrap_time_limit": True,
                   "clip_targets": True}
# The same, plus an extension beyond the paper: pi_BC also learns from the agent's episodes that end at the goal.
# And the paper's own Algorithm 3 (train_rl.py's defaults: TD only, M updated, the search around a = 0 with alpha 1).
# HER's relabelling (4 future goals a transition) gives the goal-conditioned V the agent's own failures as successes.
# V frozen: the search around BC with the offline V, only M learning (from the standard start, V's updates lost
# points on Push, where with V frozen it held its start; docs/rl.md).
VINS_RL_VARIANTS = {"vins_rl": VINS_RL_OPTIONS, "vins_rl_self_imitation": {**VINS_RL_OPTIONS, "bc_on_successes": True},
                    "vins_rl_her": {**VINS_RL_OPTIONS, "her_k": 4},
                    "vins_rl_model_only": {"around_bc": True, "freeze_value": True}, "vins_rl_paper": {}}
# From the default VINS (the search where search=auto chose it, else BC's action), V frozen: with V learning every
# standard-profile pilot lost points (docs/rl.md). pi_BC fits the demonstrations and the episodes that end at the
# goal, collected by pi_BC itself with noise (10% of half the demonstrations' action range): other actions than its
# own, and not the search's corrections, which the search would apply a second time around the new prior. Its
# ablations: no noise; the same L_bc steps on the demonstrations alone (what interaction adds); no BC updates.
OWN_SUCCESSES = {"around_bc": True, "search": "checkpoint", "freeze_value": True, "bc_on_successes": True,
                 "explore_std": 0.1, "collect_with": "bc"}
VINS_RL_VARIANTS |= {
    "vins_rl_own_successes": OWN_SUCCESSES,
    "vins_rl_own_successes_no_noise": {**OWN_SUCCESSES, "explore_std": 0.0},
    "vins_rl_bc_on_demos": {**{k: v for k, v in OWN_SUCCESSES.items() if k != "bc_on_successes"}, "bc_on_demos": True},
    "vins_rl_default_frozen": {"around_bc": True, "search": "checkpoint", "freeze_value": True},
}
# From the default, V and pi_BC frozen, M learns the agent's states as the search uses them: on the dims V reads
# (on the agent's Push states most of M's error sits on the block's rotation, which V never reads) and by V's score
# of its prediction, L_vm = (V(M(s, a)) - V(s'))^2; collected with noise around the agent's own action, so M sees
# other actions than the search's choice. The oracle model (the simulator as M, the same V) reaches 97% / 78% on
# Push 100 clean (Table 2), so M is what holds the search back there.
VINS_RL_VARIANTS["vins_rl_value_aware_model"] = {"around_bc": True, "search": "checkpoint", "freeze_value": True,
                                                 "explore_std": 0.1, "model_value_mu": 1.0, "model_loss_dims": "value"}
# The study at this machine's budget (`reproduce.py rl --rl_budget`, docs/rl.md): VINS+RL from the default and its
# ablations, the paper's Algorithm 3 and the RLPD-style peer on Push and a Meta-World task where BC has room
# (reach-v3: BC reaches the goal in 63% of episodes and holds it in 17%), 3 seeds x 3e4 env steps.
BUDGET = {"rl_tasks": ["push", "metaworld/reach-v3"], "seeds": 3, "rl_env_steps": 30_000,
          "rl_methods": ["vins_rl_own_successes", "vins_rl_own_successes_no_noise", "vins_rl_bc_on_demos",
                         "vins_rl_default_frozen", "vins_rl_value_aware_model", "vins_rl_paper", "rlpd"]}
PAPER_CLAIM = ("The paper's claim (Luo et al. 2020, Algorithm 3): initialised from VINS, the good V and M keep the"
               " policy from being destroyed early, so VINS+RL needs far fewer env steps than RL from scratch or"
               " prior demonstration-based RL (Nair et al. 2018) on Push and PickAndPlace.")


@dataclass(frozen=True)
class RLJob:
    task: str
    method: str  # a value of RL_METHODS
    seed: int
    root: str
    env_steps: int
    eval_freq: int
    eval_episodes: int
    n_demos: int = RL_DEMOS
    extra: dict = field(hash=False, compare=False, default_factory=dict)  # e.g. smaller stages for tests

    @property
    def task_dir(self) -> str:
        return self.task.replace("/", "_")

    @property
    def result_path(self) -> Path:
        return Path(self.root) / "rl" / "raw" / self.task_dir / self.method / f"seed{self.seed}.json"


def job_dir(job: RLJob, method: str) -> Path:
    """Where a method's run (or the offline start trained for the RL part, "offline_vins") of the job's task and seed
    lives."""
    return Path(job.root) / "rl" / "runs" / job.task_dir / method / f"seed{job.seed}"


# VINS+RL's stages where the RLConfig defaults (1,000 env steps of 10 Fetch episodes) do not fit the episodes: whole
# 500-step episodes on Meta-World, at the same 0.5 updates an env step.
METAWORLD_STAGES = {"n_envs": 10, "n_collect": 5000, "n_inner": 2500}


# The keys `reproduce.py rl --rl_set KEY=N` takes: VINS+RL's stages, the SAC rows', the RLPD peer's and the offline start's.
RL_EXTRA_KEYS = tuple(dict.fromkeys(("n_collect", "n_inner", "n_envs", "batch_size", "bc_steps", "learning_starts",
                                     "offline_steps", *RLPD_EXTRA)))


def is_metaworld(task: str) -> bool:
    return task.startswith("metaworld/")


def rl_tasks(names: list[str] | None) -> tuple[str, ...]:
    """The study's tasks (`--rl_tasks`): Fetch ones and metaworld/<task> ones, each once; ValueError names one that
    is neither."""
    from vins_lerobot.envs.tasks import get_task

    if not names:
        return RL_TASKS
    for name in names:
        try:
            get_task(name)
        except (KeyError, ValueError):
            raise ValueError(f"unknown --rl_tasks {name!r}: name a Fetch task (push, pick, reach) or"
                             " metaworld/<task> (e.g. metaworld/reach-v3)") from None
    return tuple(dict.fromkeys(names))


def plan_rl(root: Path, seeds: int, env_steps: int, eval_freq: int, eval_episodes: int, n_demos: int = RL_DEMOS,
            extra: dict | None = None, methods: list[str] | None = None, baseline_seeds: int | None = None,
            baseline_env_steps: int | None = None, tasks: tuple[str, ...] = RL_TASKS):
    """Every (task, method, seed) job, seed by seed (a cut-short run still compares every method) and within a
    seed the slow SAC baselines first so that the two kinds share the workers. The SAC rows run on to
    `baseline_env_steps` (default: env_steps), so a reader sees where each ends up; they run on Fetch only (they
    relabel goals). A Meta-World task starts from the Meta-World study's demonstrations (METAWORLD_DEMOS)."""
    from vins_lerobot.study.metaworld import METAWORLD_DEMOS

    methods = list(methods or RL_METHODS.values())
    n_seeds = {m: seeds if m in VINS_RL_VARIANTS or baseline_seeds is None else baseline_seeds for m in methods}
    steps = {m: env_steps if m in VINS_RL_VARIANTS or baseline_env_steps is None else baseline_env_steps
             for m in methods}
    jobs = [RLJob(task, method, seed, str(root), steps[method], eval_freq, eval_episodes,
                  METAWORLD_DEMOS if is_metaworld(task) else n_demos, dict(extra or {}))
            for method in methods for seed in range(n_seeds[method]) for task in tasks
            if not (is_metaworld(task) and method in GOAL_RELABELLING_METHODS)]
    return sorted(jobs, key=lambda j: (j.seed, j.method in VINS_RL_VARIANTS))


TRAINING_FIELDS = ("steps", "batch_size", "eval_freq", "eval_episodes")  # what makes two offline vins runs alike


def start_profile(job: RLJob) -> dict:
    """The profile VINS+RL's offline start is trained by: its study's (Fetch: the standard one; Meta-World: the
    Meta-World study's), or (`--rl_set offline_steps=N`, for tests) N steps of the quick one."""
    from vins_lerobot.study.metaworld import METAWORLD_PROFILE

    steps = job.extra.get("offline_steps")
    if steps is not None:
        return asdict(replace(QUICK, steps=steps))
    return asdict(METAWORLD_PROFILE if is_metaworld(job.task) else STANDARD)


def offline_job(job: RLJob) -> Job:
    """The offline study's vins job of the same task, demonstrations and seed: its dataset, result and checkpoint
    are VINS+RL's start (Fetch: the tables study under the root; Meta-World: the Meta-World study under root/metaworld)."""
    from vins_lerobot.study.metaworld import METAWORLD_PART

    if is_metaworld(job.task):
        return Job(job.task, job.n_demos, RL_REGIME, "vins", job.seed, str(Path(job.root) / "metaworld"),
                   start_profile(job), part=METAWORLD_PART)
    return Job(job.task, job.n_demos, RL_REGIME, "vins", job.seed, job.root, start_profile(job))


def start_data(job: RLJob) -> Path:
    """The demonstrations the agents of `job` start from."""
    offline = offline_job(job)
    return dataset_path(Path(offline.root), job.task, job.n_demos, RL_REGIME)


def start_fields(job: RLJob) -> dict:
    """What a VINS+RL result records of its start, and what a finished one must match."""
    profile = start_profile(job)
    return {k: profile[k] for k in TRAINING_FIELDS}


def vins_checkpoint(job: RLJob) -> Path:
    """VINS+RL's start: the offline vins checkpoint of this seed by the standard profile (bounded V, the stopping
    rule's best checkpoint). The tables study's, where its result for this seed names one trained alike; otherwise
    trained here once (`--rl_set offline_steps=N`: N steps of the quick profile, for tests). The RL jobs of one task
    and seed share it: the second waits for the first."""
    from vins_lerobot.locks import exclusive

    profile = start_profile(job)
    study = offline_job(job).result_path
    if study.is_file():
        result = json.loads(study.read_text())
        path = Path(result["methods"]["VINS"]["policy_path"])
        if (all(result["job"]["profile"].get(k) == profile[k] for k in TRAINING_FIELDS)
                and (path / "model.safetensors").is_file()):
            return path
    run_dir = job_dir(job, "offline_vins")
    done = run_dir.parent / f"{run_dir.name}.finished.json"  # beside it: a killed training leaves checkpoints too
    with exclusive(run_dir, "--work_dir", wait=True):
        if done.is_file():
            return run_dir / "checkpoints" / json.loads(done.read_text())["checkpoint"] / "pretrained_model"
        trained = train_policy(start_data(job), run_dir, "vins", {}, Profile(**profile), job.seed)
        chosen = "best" if trained.best_step is not None else "last"  # the stopping rule's choice, if it ran
        write_json(done, {"checkpoint": chosen, "best_step": trained.best_step, "steps": trained.steps,
                          "profile": profile})
        return run_dir / "checkpoints" / chosen / "pretrained_model"


def run_rl_job(job: RLJob) -> dict:
    import time

    from vins_lerobot.data.demos import dataset_seeds
    from vins_lerobot.envs.fetch import get_task
    from vins_lerobot.rl.baselines import BaselineConfig, run_baseline
    from vins_lerobot.rl.vins_rl import RLConfig, train_rl
    from vins_lerobot.seeds import evaluation_seeds

    tic = time.perf_counter()
    data, run_dir = start_data(job), job_dir(job, job.method)
    if job.method in VINS_RL_VARIANTS:
        if not (run_dir / "checkpoints" / "last").is_dir():
            shutil.rmtree(run_dir, ignore_errors=True)  # killed before its first checkpoint: start over
        cfg = RLConfig(**VINS_RL_VARIANTS[job.method], policy_path=vins_checkpoint(job), task=job.task, env_steps=job.env_steps,
                       eval_freq=job.eval_freq, eval_episodes=job.eval_episodes, seed=job.seed, dataset_root=data,
                       output_dir=run_dir, **stages(job))
        result = train_rl(cfg, progress=False, log=lambda *_: None)  # resumes a killed job from its checkpoint
    elif job.method == "rlpd":
        from vins_lerobot.rl.rlpd import RLPDConfig, train_rlpd

        cfg = RLPDConfig(data, run_dir, task=job.task, env_steps=job.env_steps, eval_freq=job.eval_freq,
                         eval_episodes=job.eval_episodes, seed=job.seed,
                         **{k: v for k, v in job.extra.items() if k in RLPD_EXTRA})
        result = train_rlpd(cfg, log=lambda *_: None)  # resumes a killed job from its checkpoint
    else:
        seeds = evaluation_seeds(job.eval_episodes, dataset_seeds(data))  # the same seeds as train_rl's
        cfg = BaselineConfig(job.method, env_steps=job.env_steps, eval_freq=job.eval_freq,
                             eval_episodes=job.eval_episodes, seed=job.seed,
                             **{k: v for k, v in job.extra.items() if k in ("bc_steps", "learning_starts")})
        result = run_baseline(cfg, get_task(job.task), data, seeds, run_dir)  # resumes a killed job
    # This run's wall time, evaluations included (a resumed job's: since it resumed)
    out = {"job": {k: v for k, v in asdict(job).items() if k != "root"}, "curve": result["curve"],
           "seconds": time.perf_counter() - tic}
    if job.method in VINS_RL_VARIANTS:
        out["options"], out["start"] = VINS_RL_VARIANTS[job.method], start_fields(job)
    write_json(job.result_path, out)
    return out


def make_rl_datasets(jobs: list[RLJob]) -> None:
    """The demonstrations every job starts from, made where missing, in its offline study's folder."""
    from vins_lerobot.study.jobs import make_study_datasets

    for job in {(j.task, j.n_demos): j for j in jobs}.values():
        make_study_datasets(Path(offline_job(job).root), [(job.task, job.n_demos)], [RL_REGIME])


def stages(job: RLJob) -> dict:
    """VINS+RL's stage options for the job: its family's, then `--rl_set`'s."""
    own = METAWORLD_STAGES if is_metaworld(job.task) else {}
    return {**own, **{k: v for k, v in job.extra.items() if k in ("n_collect", "n_inner", "n_envs", "batch_size")}}


def stale_results(jobs: list[RLJob]) -> list[Path]:
    """Finished VINS+RL results made with other options than their method's, or from another offline start (they
    would mix two variants in one row)."""
    def stale(j: RLJob) -> bool:
        r = json.loads(j.result_path.read_text())
        return r.get("options") != VINS_RL_VARIANTS[j.method] or r.get("start") != start_fields(j)

    return [j.result_path for j in jobs if j.method in VINS_RL_VARIANTS and j.result_path.exists() and stale(j)]


METRICS = {"success_rate": "goal reached at any step, the paper's measure",
           "final_success_rate": "goal held at the last step, what the RL return rewards"}


def success_at(curve: list[dict], steps: int, metric: str = "success_rate") -> float | None:
    """Success at the last evaluation at or before `steps` env steps, if the run got that far."""
    if curve[-1]["env_steps"] < steps:
        return None
    return [c for c in curve if c["env_steps"] <= steps][-1][metric]


def mean_std_cell(values: list[float | None]) -> str:
    """'mean ± std' in %, over the seeds that got this far; no spread from one seed, '-' from none."""
    values = [v for v in values if v is not None]
    spread = f" ± {100 * np.std(values, ddof=1):.1f}" if len(values) > 1 else ""
    return f"{100 * np.mean(values):.1f}{spread}" if values else "-"


def outcomes_at(curves: dict[int, list[dict]], steps: int, metric: str) -> dict[int, np.ndarray]:
    """Each seed's episode outcomes (1 / 0) at its evaluation of `steps` env steps, where it recorded them."""
    from vins_lerobot.eval.rollout import outcome_array

    points = {seed: [p for p in curve if p["env_steps"] == steps and "episodes" in p] for seed, curve in curves.items()}
    measure = metric.removesuffix("_rate")  # episode_outcomes names the measures without it
    return {seed: outcome_array(found[0]["episodes"][measure]) for seed, found in points.items() if found}


def differences_table(task_runs: dict[str, dict[int, list[dict]]], columns: list[int], metric: str) -> list[str]:
    """Each row's change from its own start at the last evaluation all its seeds reached, and its difference from
    the RLPD-style peer there, both paired by seed and episode with a 95% interval (rows whose curves keep no
    episode outcomes are left out)."""
    from vins_lerobot.study.stats import difference

    names = {v: k for k, v in RL_METHODS.items()}
    peer = task_runs.get("rlpd", {})
    body = []
    for method, curves in task_runs.items():
        last = [s for s in columns if all(c[-1]["env_steps"] >= s for c in curves.values())]
        if not last:
            continue
        at, start = outcomes_at(curves, last[-1], metric), outcomes_at(curves, 0, metric)
        change = difference(at, start)
        if change is None:
            continue
        versus = difference(at, outcomes_at(peer, last[-1], metric)) if method != "rlpd" else None
        body.append([names[method], f"{change.n_seeds} x {change.n_episodes}", f"{last[-1]:,}",
                     f"{100 * np.mean([a.mean() for a in start.values()]):.1f}",
                     f"{100 * np.mean([a.mean() for a in at.values()]):.1f}", change.cell(), change.verdict,
                     versus.cell() if versus else "", versus.verdict if versus else ""])
    if not body:
        return []
    return [f"Change from its own start and difference from the RLPD-style peer ({METRICS[metric].split(',')[0]};"
            " paired by seed and episode, 95% interval):", "",
            *markdown_table(["method", "seeds x episodes", "at env steps", "start", "then", "then - start", "verdict",
                             "then - RLPD-style peer", "verdict"], body), ""]


def option_flags(options: dict) -> list[str]:
    """RLConfig options as train_rl.py's flags (a flag off, or at its default, is left out)."""
    from vins_lerobot.rl.vins_rl import RLConfig, flag

    defaults = {k: f.default for k, f in RLConfig.__dataclass_fields__.items()}
    out = []
    for key, value in options.items():
        if value == defaults.get(key):
            continue
        out.append(flag(key) if value is True else f"{flag(key)} {value}")
    return out


def write_rl_results(root: Path, out: Path, meta: str) -> list[Path]:
    """results/rl_table.md (success at each evaluation some run reached, and each row's paired change from its
    start) and results/rl_curves.png; `meta` says how they were made."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs: dict = {}  # (task, method) -> seed -> curve
    for path in sorted((Path(root) / "rl" / "raw").glob("*/*/seed*.json")):
        r = json.loads(path.read_text())
        runs.setdefault((r["job"]["task"], r["job"]["method"]), {})[r["job"]["seed"]] = r["curve"]
    names = {v: k for k, v in RL_METHODS.items()}
    lines = ["# VINS+RL against RL baselines", "", f"Success %, mean ± std over seeds; {meta}.", "", PAPER_CLAIM, ""]
    reached = max((c[-1]["env_steps"] for curves in runs.values() for c in curves.values()), default=0)
    columns = [s for s in (*CHECKPOINT_STEPS, *LONG_RUN_STEPS) if s <= reached]
    header = [f"{s:,} env steps" for s in columns]
    tasks = [*(t for t in RL_TASKS if any(k[0] == t for k in runs)), *sorted({k[0] for k in runs} - set(RL_TASKS))]
    shown = [m for m in VINS_RL_VARIANTS if any(k[1] == m for k in runs)]
    if shown:
        lines += ["The VINS+RL rows' `train_rl.py` options (none: the paper's Algorithm 3):", "",
                  *(f"- {names[m]}: {' '.join(option_flags(VINS_RL_VARIANTS[m])) or 'none'}" for m in shown), ""]
    for task in tasks:
        lines += [f"## {task}", ""]
        task_runs = {m: runs[(task, m)] for m in RL_METHODS.values() if (task, m) in runs}
        for metric, meaning in METRICS.items():
            lines += [f"### {meaning}", ""]
            rows = []
            for method, curves in task_runs.items():
                cells = [mean_std_cell([success_at(c, steps, metric) for c in curves.values()])
                         for steps in [0, *columns]]
                rows.append([names[method], str(len(curves)), *cells])
            lines += markdown_table(["method", "seeds", "start", *header], rows) + [""]
            lines += differences_table(task_runs, columns, metric)
    table = Path(out) / "rl_table.md"
    write_text(table, "\n".join(lines))
    panels = tasks or list(RL_TASKS)
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False)
    colors = {method: f"C{i}" for i, method in enumerate(RL_METHODS.values())}  # one colour per method on every panel
    for ax, task in zip(axes[0], panels, strict=True):
        for method in RL_METHODS.values():
            curves = list(runs.get((task, method), {}).values())
            if not curves:
                continue
            length = min(len(c) for c in curves)
            x = np.array([c["env_steps"] for c in curves[0][:length]])
            y = 100 * np.array([[p["success_rate"] for p in c[:length]] for c in curves])
            final = 100 * np.array([[p["final_success_rate"] for p in c[:length]] for c in curves])
            label = f"{names[method]} ({len(curves)} seed{'' if len(curves) == 1 else 's'})"
            ax.plot(x, y.mean(0), label=label, color=colors[method])
            ax.fill_between(x, y.mean(0) - y.std(0), y.mean(0) + y.std(0), alpha=0.2, color=colors[method])
            ax.plot(x, final.mean(0), ls="--", lw=1, color=colors[method])
        ax.set_title(f"{task} (solid: goal reached at any step; dashed: held at the last step)", fontsize=9)
        ax.set_xlabel("env steps")
        ax.set_ylabel("success %")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        if ax.lines:  # a task with no runs yet gets an empty panel, not a warning
            ax.legend(fontsize=8)
    fig.tight_layout()
    png = Path(out) / "rl_curves.png"
    save_figure(fig, png)
    return [table, png]
