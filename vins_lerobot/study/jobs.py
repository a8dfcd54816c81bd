"""The study on our demonstrations: Table 1 (BC vs VINS), Table 2 (ablations), the demo-count curves and
self-correction under perturbation.

A job is one (dataset, variant, training seed): train the variant by the profile's stopping rule, then
evaluate every method built on it (VINS, VINS w/o BC and the oracle-model rows all use the same trained
vins checkpoint), unperturbed and, where the profile asks, under each perturbation; the scripted expert's
reference rows are one job per dataset. Each job writes `raw/<dataset>/<variant>/seed<k>.json` atomically,
with every episode's outcome (for paired differences); finished jobs are skipped on a rerun.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from vins_lerobot.atomic import write_json
from vins_lerobot.data.check import FINGERPRINT_SCHEME, dataset_fingerprint
from vins_lerobot.data.demos import DemoConfig, make_demos
from vins_lerobot.study.records import evaluate_methods, method_overrides
from vins_lerobot.study.settings import (
    CURVE_METHODS,
    CURVE_TASKS,
    DEMO_CURVE_METHODS,
    EXPERT,
    MARGIN_METHOD,
    METAWORLD_EXTRA_METHODS,
    METAWORLD_EXTRA_VARIANTS,
    METAWORLD_PART,
    METHODS,
    PAPER_DATASETS,
    PEER_BATCH_SIZES,
    PEER_METHODS,
    PEER_PACKAGES,
    PEER_VARIANTS,
    PERTURB_TASKS,
    PERTURBATIONS,
    REGIMES,
    SEARCH_ALWAYS_METHOD,
    TABLE1_METHODS,
    VARIANTS,
    Profile,
)


class TrainingJob:
    """What the study's training jobs share: their dataset's name and their folders, keyed by `trained` (the
    variant or method a job trains) and the training seed."""

    task: str
    n_demos: int
    regime: str
    seed: int
    root: str

    trained: str  # a property of each subclass

    @property
    def dataset(self) -> str:
        return f"{self.task.replace('/', '_')}_{self.n_demos}_{self.regime}"

    @property
    def result_path(self) -> Path:
        return Path(self.root) / "raw" / self.dataset / self.trained / f"seed{self.seed}.json"

    @property
    def run_dir(self) -> Path:
        return Path(self.root) / "runs" / self.dataset / self.trained / f"seed{self.seed}"


@dataclass(frozen=True)
class Job(TrainingJob):
    task: str
    n_demos: int
    regime: str
    variant: str  # a key of VARIANTS, or "expert" (the scripted expert's reference rows)
    seed: int
    root: str  # the study's output folder
    profile: dict = field(hash=False, compare=False, default_factory=dict)
    # "tables" (Tables 1-2, perturbations), "demos" (a demo-count curve point), "peers" or METAWORLD_PART
    part: str = "tables"

    @property
    def trained(self) -> str:
        return self.variant

    def methods(self) -> list[str]:
        if self.variant == "expert":
            return [EXPERT]
        if self.part == "peers":
            return [m for m, (v, _, _) in PEER_METHODS.items() if v == self.variant]
        names = [m for m, (v, _, _) in METHODS.items() if v == self.variant]
        if self.part == METAWORLD_PART:
            return [m for m in names if m in CURVE_METHODS] + [m for m, (v, _, _) in METAWORLD_EXTRA_METHODS.items()
                                                               if v == self.variant]
        if self.part == "demos":
            return [m for m in names if m in DEMO_CURVE_METHODS]
        reach = [*TABLE1_METHODS, SEARCH_ALWAYS_METHOD, MARGIN_METHOD]
        return [m for m in names if m in reach] if self.task == "reach" else names

    @property
    def trials(self) -> int:
        """Evaluation episodes per method: a demo-count curve point's (a peer's there too) or the tables'."""
        profile = Profile(**self.profile)
        on_curve = self.part == "demos" or (self.part == "peers" and on_demo_curve(self.task, self.n_demos, profile))
        return profile.demo_trials if on_curve else profile.trials

    def perturbations(self) -> list[tuple[str, float]]:
        """The perturbation points this job evaluates (its methods of CURVE_METHODS, or the expert)."""
        profile = Profile(**self.profile)
        if (self.part not in ("tables", "peers") or self.task not in PERTURB_TASKS or self.n_demos != profile.perturb_demos
                or not profile.perturb_seeds or (self.variant != "expert" and self.seed >= profile.perturb_seeds)):
            return []
        return PERTURBATIONS


# The fields that size a run's plan (how many seeds and curve points) but no job's result: a run of a part
# (`--demo_counts 25`, fewer `--seeds`) shares its finished jobs with the whole profile's.
PLAN_FIELDS = ("seeds", "demo_counts", "demo_seeds")


def stale_results(jobs: list[Job]) -> list[Path]:
    """Finished results made with another profile than their job's (a rerun would mix the two)."""
    def result_fields(profile: dict) -> dict:
        return {k: v for k, v in json.loads(json.dumps(profile)).items() if k not in PLAN_FIELDS}

    return [job.result_path for job in jobs if job.result_path.exists() and result_fields(
        json.loads(job.result_path.read_text())["job"].get("profile") or {}) != result_fields(job.profile)]


def dataset_path(root: Path, task: str, n: int, regime: str) -> Path:
    from vins_lerobot.envs.tasks import get_task

    t = get_task(task)
    return Path(root) / "datasets" / f"{t.family}_{t.name}_{n}_{regime}"


def make_study_datasets(root: Path, datasets: list[tuple[str, int]], regimes: list[str]) -> None:
    """The demonstrations, made once (seed 0) before any job starts, and each task's held-out ones for the ranking
    diagnostic; existing ones are kept."""
    for task, n in datasets:
        for regime in regimes:
            out = dataset_path(root, task, n, regime)
            if not out.exists():
                make_demos(DemoConfig(task=task, n=n, seed=0, noise=REGIMES[regime], out=out), progress=False)
    make_heldout_datasets(root, sorted({task for task, _ in datasets}))


# The diagnostic's held-out expert frames: clean demonstrations of a seed no training set or validation uses.
HELDOUT_DEMOS, HELDOUT_SEED = 5, 999


def heldout_path(root: Path, task: str) -> Path:
    from vins_lerobot.envs.tasks import get_task

    t = get_task(task)
    return Path(root) / "datasets" / f"{t.family}_{t.name}_heldout"


def make_heldout_datasets(root: Path, tasks: list[str]) -> None:
    """Each task's held-out expert demonstrations for the ranking diagnostic, made once; existing ones are kept."""
    for task in tasks:
        out = heldout_path(root, task)
        if not out.exists():
            make_demos(DemoConfig(task=task, n=HELDOUT_DEMOS, seed=HELDOUT_SEED, noise=0.0, out=out), progress=False)


def demo_curve_datasets(datasets: list[tuple[str, int]], profile: Profile) -> list[tuple[str, int]]:
    """The demo-count curves' extra datasets: CURVE_TASKS at the profile's counts, minus the tables' own."""
    tasks = [t for t in CURVE_TASKS if any(task == t for task, _ in datasets)]
    return [(t, n) for t in tasks for n in profile.demo_counts if (t, n) not in datasets]


def on_demo_curve(task: str, n: int, profile: Profile) -> bool:
    """A dataset of the demo-count curves only (not the tables'): its jobs evaluate the curves' demo_trials."""
    return (task, n) in demo_curve_datasets(PAPER_DATASETS, profile)


def plan(root: Path, datasets: list[tuple[str, int]], regimes: list[str], profile: Profile) -> list[Job]:
    """Every job: the expert's reference rows (cheap) first, then seed by seed every setting of the tables and
    every extra point of the demo-count curves (so a partial run covers every setting and every curve point)."""
    p = asdict(profile)
    jobs = []
    if profile.perturb_seeds:
        jobs += [Job(t, n, regime, "expert", 0, str(root), p) for t, n in datasets
                 if t in PERTURB_TASKS and n == profile.perturb_demos for regime in regimes]
    demo_seeds = profile.demo_seeds if profile.demo_counts else 0
    for seed in range(max(profile.seeds, demo_seeds)):
        for task, n in datasets if seed < profile.seeds else []:
            for regime in regimes:
                for variant in VARIANTS:
                    if task == "reach" and variant == "vins_no_ns":
                        continue  # Table 2 has no Reach column
                    jobs.append(Job(task, n, regime, variant, seed, str(root), p))
        for task, n in demo_curve_datasets(datasets, profile) if seed < demo_seeds else []:
            for regime in regimes:
                jobs += [Job(task, n, regime, variant, seed, str(root), p, part="demos") for variant in VARIANTS]
    return jobs


def plan_peers(root: Path, datasets: list[tuple[str, int]], regimes: list[str], profile: Profile, seeds: int,
               peers: list[str]) -> list[Job]:
    """The peers' jobs and the study's BC and VINS jobs they are compared with (the same jobs as the study's
    own, so finished ones are shared), seed by seed."""
    p = asdict(profile)
    jobs = []
    for seed in range(seeds):
        for task, n in datasets:
            part = "demos" if on_demo_curve(task, n, profile) else "tables"
            for regime in regimes:
                jobs += [Job(task, n, regime, variant, seed, str(root), p, part=part) for variant in ("bc", "vins")]
                jobs += [Job(task, n, regime, peer, seed, str(root), p, part="peers") for peer in peers]
    return jobs


def missing_peer_packages(peers: list[str]) -> list[str]:
    """A line per peer whose package is not installed, naming it and the install command."""
    import importlib.util

    return [f"the {peer} peer needs the package '{module}', which is not installed: {install}"
            for peer in peers for module, install in [PEER_PACKAGES[peer]] if importlib.util.find_spec(module) is None]


def policy_config(policy_type: str, fields: dict):
    """The LeRobot policy config of one of the study's policy types, from a table of fields (whose
    normalization_mapping names the modes)."""
    from lerobot.configs.types import NormalizationMode
    from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig

    from vins_lerobot.policies.bc.configuration_bc import BcConfig
    from vins_lerobot.policies.iql.configuration_iql import IqlConfig
    from vins_lerobot.policies.vins.configuration_vins import VinsConfig

    config_class = {"bc": BcConfig, "vins": VinsConfig, "diffusion": DiffusionConfig, "iql": IqlConfig}[policy_type]
    if "normalization_mapping" in fields:
        fields = {**fields, "normalization_mapping": {k: NormalizationMode(v)
                                                      for k, v in fields["normalization_mapping"].items()}}
    return config_class(**fields)


def train_policy(data: Path, run_dir: Path, policy_type: str, fields: dict, profile: Profile, seed: int):
    """Train one policy on a study dataset into run_dir (from scratch) by the profile's stopping rule; returns
    the TrainResult (its best_step is the checkpoint checkpoints/best names, None without the rule). Training
    ends early at a validation success of 100%, where the rule's choice is already fixed."""
    import torch
    from lerobot.configs.default import DatasetConfig, EvalConfig
    from lerobot.configs.train import TrainPipelineConfig

    from vins_lerobot.eval.learning_curve import dataset_validation
    from vins_lerobot.training.in_memory import train

    if not (data / "meta" / "info.json").is_file():  # LeRobotDataset would go to the Hugging Face Hub instead
        raise FileNotFoundError(f"no LeRobot dataset at {data}; make it with pipelines/make_demos.py or rerun the study")
    torch.set_num_threads(1)
    shutil.rmtree(run_dir, ignore_errors=True)  # an interrupted job starts over
    cfg = TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=f"local/{data.name}", root=str(data)), policy=policy_config(policy_type, fields),
        output_dir=run_dir, steps=profile.steps, batch_size=profile.batch_size, save_freq=profile.steps,
        num_workers=0, eval_freq=profile.eval_freq, seed=seed,
        eval=EvalConfig(n_episodes=profile.eval_episodes, batch_size=min(10, profile.eval_episodes)),
    )
    return train(cfg, progress=False, stop_at_ceiling=True, validation=dataset_validation(data))


def is_vins(job: Job) -> bool:
    return {**VARIANTS, **PEER_VARIANTS, **METAWORLD_EXTRA_VARIANTS}.get(job.variant, ("",))[0] == "vins"


def finished_result(job: Job) -> dict | None:
    """The job's finished result, or None: none written, or a vins one from before search=auto existed (it records
    no search choice, and its "VINS" searched always)."""
    if not job.result_path.exists():
        return None
    result = json.loads(job.result_path.read_text())
    return result if is_current(job, result) else None


def is_current(job: Job, result: dict) -> bool:
    """Whether today's code keeps a written result as its job's: not one trained on another dataset than the one on
    disk (the pair VINS - BC must share the demonstrations), not a vins one of an older search rule."""
    if trained_on_another_dataset(job, result):
        return False
    return not is_vins(job) or ("search" in result and not kept_an_unconfirmed_search(job, result))


def trained_on_another_dataset(job: Job, result: dict) -> bool:
    """The result records the fingerprint of a dataset other than the job's on disk (none there: no verdict)."""
    recorded = result.get("dataset_fingerprint")
    if recorded is None or not recorded.startswith(FINGERPRINT_SCHEME) or job.variant == "expert":
        return False
    today = dataset_fingerprint(dataset_path(Path(job.root), job.task, job.n_demos, job.regime))
    return today is not None and today != recorded


def current_results(root: Path, pattern: str = "*/*/seed*.json") -> list[dict]:
    """The results under root/raw that today's code keeps as finished: a vins result from an older search rule,
    whose job reruns, is in no table (a table mixing it with today's seeds would pair two methods as one)."""
    results = []
    for path in sorted((Path(root) / "raw").glob(pattern)):
        result = json.loads(path.read_text())
        if "job" in result and not is_current(Job(**{**result["job"], "root": str(root)}), result):
            continue
        results.append(result)
    return results


def kept_an_unconfirmed_search(job: Job, result: dict) -> bool:
    """A search=auto result whose validation kept the search at some step without fresh episodes confirming it (the
    rule before confirmation): the checkpoint, and the step the stopping rule chose, may differ under today's rule.
    One that refused at every step is today's result too, since confirmation only ever refuses."""
    reason = result["search"].get("search_reason") or ""
    if result["search"].get("rule") == SEARCH_RULE:
        return False  # chosen by today's rule
    if result["search"].get("search") != "auto" or not reason.startswith("validation at step"):
        return False  # searches always or never, or chosen on held-out demonstrations: no validation episodes
    if result["search"].get("search_chosen"):
        return "(confirmed)" not in reason
    from vins_lerobot.eval.learning_curve import CURVE_CSV, read_curve

    curve = job.run_dir / CURVE_CSV
    if not curve.is_file():  # run folders stay out of git: a clone keeps the results its study kept with their curves
        return False
    return any(r.get("search_chosen") == 1.0 and "confirm_gain" not in r for r in read_curve(curve))


SEARCH_RULE = "validation confirmed on fresh episodes"  # how search=auto chose, in the results it writes


def search_record(checkpoint: Path) -> dict:
    """What a vins checkpoint's search=auto chose, and why (from its config.json)."""
    config = json.loads((Path(checkpoint) / "config.json").read_text())
    return {k: config.get(k) for k in ("search", "search_chosen", "search_reason")}


def needs_ranking(job: Job) -> bool:
    """A vins job of the tables or of Meta-World reports its V through M's ranking accuracy on held-out expert frames."""
    return job.part in ("tables", METAWORLD_PART) and is_vins(job)


def heldout_ranking(job: Job, checkpoint: Path) -> dict:
    """The diagnostic of a vins checkpoint: P[V(M(s, a_expert)) > V(M(s, pi_BC(s)))] on the task's held-out
    expert frames, and the seconds it took."""
    from vins_lerobot.eval.diagnose import ranking_on_dataset

    tic = time.perf_counter()
    data = heldout_path(Path(job.root), job.task)
    accuracy, frames = ranking_on_dataset(checkpoint, data)
    return {"ranking_accuracy": accuracy, "dataset": data.name, "frames": frames,
            "seconds": time.perf_counter() - tic}


def unfinished(job: Job) -> bool:
    """A job to run: a method or the ranking diagnostic missing (the diagnostic only where the checkpoint it
    measures is still on disk or the job trains anyway)."""
    if missing_methods(job):
        return True
    result = finished_result(job)
    return needs_ranking(job) and "heldout_ranking" not in result and own_checkpoint(job, result) is not None


def own_checkpoint(job: Job, result: dict) -> Path | None:
    """The checkpoint a finished result was evaluated on, if it is still on disk in the job's own run folder (a
    result renamed from another variant names that variant's folder, which may hold another checkpoint now)."""
    if not result["methods"]:
        return None
    checkpoint = Path(next(iter(result["methods"].values()))["policy_path"])
    inside = Path(os.path.abspath(checkpoint)).is_relative_to(os.path.abspath(job.run_dir))
    return checkpoint if inside and (checkpoint / "model.safetensors").is_file() else None


def missing_methods(job: Job) -> list[str]:
    """The job's methods its finished result lacks, or holds as evaluated with other overrides than today's (all of
    them when there is no result)."""
    result = finished_result(job)
    if result is None:
        return job.methods()
    profile = Profile(**job.profile)
    stale = [m for m in job.methods() if "overrides" in result["methods"].get(m, {})
             and result["methods"][m]["overrides"] != method_overrides(m, job.part, profile)]
    return [m for m in job.methods() if m not in result["methods"] or m in stale]


def run_job(job: Job) -> dict:
    """Train one variant with one seed (the expert: none), evaluate its methods, write the job's raw result.

    A finished result that lacks some of the job's methods (a method added to the study since) gets only those
    evaluated, on its own checkpoint. A checkpoint no longer on disk is trained again first: on the CPU the same
    seed gives the same weights, so when the retrained run's losses and chosen step match the result's, only
    the added methods are evaluated; otherwise every method is, and the result is replaced."""
    profile = Profile(**job.profile)
    data = dataset_path(Path(job.root), job.task, job.n_demos, job.regime)
    run_dir = job.run_dir
    previous = finished_result(job)
    seconds = {"training": 0.0, "validation and checkpoints": 0.0}
    trained, checkpoint = None, None
    if job.variant == "expert":
        shutil.rmtree(run_dir, ignore_errors=True)
    else:
        if previous is not None:
            checkpoint = own_checkpoint(job, previous)
        if checkpoint is None:
            trained, checkpoint, seconds = train_job(job, profile, data, run_dir)
        if previous is not None and (trained is None or (trained.best_step, trained.last_logs)
                                     == (previous["best_step"], previous["train_losses"])):
            todo = missing_methods(job)
            methods, perturbed, eval_seconds = evaluate_methods(job, profile, checkpoint, data, run_dir, todo)
            previous["methods"].update(methods)
            previous.setdefault("perturbed", {}).update(perturbed)
            if needs_ranking(job) and "heldout_ranking" not in previous:
                previous["heldout_ranking"] = heldout_ranking(job, checkpoint)
                eval_seconds["diagnostic"] = previous["heldout_ranking"]["seconds"]
            for part, value in {**seconds, **eval_seconds}.items():  # retraining is work this result cost too
                previous["seconds"][part] = previous["seconds"].get(part, 0.0) + value
            if trained is not None:  # retrained to the same losses: the dataset on disk is the one it trained on
                previous.setdefault("dataset_fingerprint", dataset_fingerprint(data))
            if todo:
                previous.setdefault("added_methods", {}).update({m: git_commit() for m in todo})
            write_json(job.result_path, previous)
            return previous
    methods, perturbed, eval_seconds = evaluate_methods(job, profile, checkpoint, data, run_dir, job.methods())
    result = {"job": {k: v for k, v in asdict(job).items() if k != "root"}, "git_commit": git_commit(),
              "train_seconds": trained.seconds if trained else 0.0,
              "train_losses": trained.last_logs if trained else {},
              "best_step": trained.best_step if trained else None, "trained_steps": trained.steps if trained else 0,
              "seconds": {**seconds, **eval_seconds},
              "methods": methods, "perturbed": perturbed, "dataset_fingerprint": dataset_fingerprint(data)}
    if is_vins(job):
        result["search"] = {**search_record(checkpoint), "rule": SEARCH_RULE}
    if needs_ranking(job):
        result["heldout_ranking"] = heldout_ranking(job, checkpoint)
        result["seconds"]["diagnostic"] = result["heldout_ranking"]["seconds"]
    write_json(job.result_path, result)
    return result


def train_job(job: Job, profile: Profile, data: Path, run_dir: Path):
    """Train the job's variant by the stopping rule: the result, its chosen checkpoint and the seconds spent."""
    start = time.perf_counter()
    policy_type, fields = {**VARIANTS, **PEER_VARIANTS, **METAWORLD_EXTRA_VARIANTS}[job.variant]
    batch_size = PEER_BATCH_SIZES.get(job.variant, profile.batch_size)
    trained = train_policy(data, run_dir, policy_type, fields, replace(profile, batch_size=batch_size), job.seed)
    checkpoint = run_dir / "checkpoints" / ("best" if trained.best_step is not None else "last") / "pretrained_model"
    return trained, checkpoint, {"training": trained.seconds,
                                 "validation and checkpoints": time.perf_counter() - start - trained.seconds}


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
