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
import shutil
import subprocess
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from vins_lerobot.atomic import write_json
from vins_lerobot.data.demos import DemoConfig, make_demos

REGIMES = {"clean": 0.0, "noisy": 0.2}  # noise std on the executed demo actions
PAPER_DATASETS = [("reach", 10), ("pick", 100), ("pick", 200), ("push", 100), ("push", 200)]
TASK_TITLES = {"reach": "Reach", "pick": "Pick", "push": "Push"}
VARIANTS = {  # what is trained: policy type and config fields
    "bc": ("bc", {}),
    "vins": ("vins", {}),
    "vins_no_ns": ("vins", {"negative_sampling": False}),
}
# method -> (variant, eval-time overrides, oracle model); "K_ORACLE" is replaced by the profile's value.
METHODS = {
    "BC": ("bc", {}, False),
    "VINS": ("vins", {}, False),
    "VINS w/o BC (a0 = 0)": ("vins", {"use_bc_prior": False, "alpha": 1.0}, False),
    "VINS w/ oracle model w/o BC": ("vins", {"use_bc_prior": False, "alpha": 1.0, "n_candidates": "K_ORACLE"}, True),
    "VINS w/ oracle model": ("vins", {"n_candidates": "K_ORACLE"}, True),
    "VINS w/o negative sampling": ("vins_no_ns", {}, False),
    # Beyond the paper: a0 is kept unless a candidate's V beats it by 0.1 step (chosen on validation seeds,
    # docs/evaluation-and-study.md: the plain argmax leaves the goal once reached where BC is near perfect).
    "VINS, search margin 0.1": ("vins", {"search_margin": 0.1}, False),
}
# Meta-World only (study/metaworld.py): VINS searching a smaller radius around BC's action, chosen on validation
# seeds of push-v3 and pick-place-v3, where the default radius's search followed V's noise (docs/evaluation-and-study.md).
METAWORLD_EXTRA_METHODS = {"VINS, search radius 0.03": ("vins", {"alpha": 0.03}, False)}
TABLE1_METHODS = ["BC", "VINS"]
MARGIN_METHOD = "VINS, search margin 0.1"
PAPER = {  # success %, mean and std over 10 seeds (Luo et al. 2020, Tables 1-2)
    "BC": {"reach_10": (98.6, 0.1), "pick_100": (66.8, 1.1), "pick_200": (82.0, 0.8), "push_100": (37.3, 1.1), "push_200": (51.3, 0.6)},
    "VINS": {"reach_10": (99.3, 0.1), "pick_100": (75.7, 1.0), "pick_200": (84.0, 0.5), "push_100": (44.0, 1.5), "push_200": (55.2, 0.7)},
    "VINS w/o BC (a0 = 0)": {"pick_100": (28.5, 1.1), "pick_200": (43.6, 1.2), "push_100": (14.3, 0.5), "push_200": (24.9, 1.3)},
    "VINS w/ oracle model w/o BC": {"pick_100": (51.4, 1.4), "pick_200": (62.3, 1.1), "push_100": (40.7, 1.4), "push_200": (42.9, 1.3)},
    "VINS w/ oracle model": {"pick_100": (76.3, 1.4), "pick_200": (87.0, 0.7), "push_100": (48.7, 1.2), "push_200": (63.8, 1.3)},
    "VINS w/o negative sampling": {"pick_100": (48.5, 2.1), "pick_200": (71.6, 0.9), "push_100": (29.3, 1.2), "push_200": (38.7, 1.5)},
}


# Self-correction is tested on Push and Pick (the profile's demo count, both regimes) with these perturbations
# (eval/perturb.py; magnitudes in metres, zero being the unperturbed evaluation itself).
PERTURB_TASKS = ["push", "pick"]
PERTURBATIONS = [("gripper", 0.05), ("gripper", 0.1), ("gripper", 0.2), ("object", 0.03), ("object", 0.06),
                 ("object", 0.12)]
CURVE_TASKS = ["push", "pick"]  # the demo-count curves: these tasks at the profile's demo counts
CURVE_METHODS = ["BC", "VINS", "VINS w/o negative sampling"]
# The demo-count curves' points also evaluate the search margin (Pick's fix), where BC has room to be beaten.
DEMO_CURVE_METHODS = [*CURVE_METHODS, MARGIN_METHOD]
EXPERT = "Scripted expert"

# Peers (`pipelines/reproduce.py peers`): stock LeRobot policies trained on the same datasets by the same stopping
# rule, evaluated on the same seeds and perturbations as BC and VINS (whose study jobs they share); Pick 25 is the
# demo-count curves' point where BC has room (its jobs, and the peers' there, evaluate the curves' demo_trials).
PEER_DATASETS = [("push", 100), ("pick", 100), ("pick", 25)]
PEER_SEEDS = 3
# LeRobot's Diffusion Policy sized for a CPU: a two-level UNet (64, 128 channels, 0.8M parameters against the
# default's 250M) with kernel 3, DDIM with 10 denoising steps at inference (the default DDPM runs 100); the
# default horizon (16), observation steps (2) and executed steps (8). The goal (observation.environment_state) is
# min-max normalised as the state is (Diffusion's defaults leave that key out).
DIFFUSION_FIELDS = {
    "down_dims": (64, 128), "kernel_size": 3, "diffusion_step_embed_dim": 64, "noise_scheduler_type": "DDIM",
    "num_inference_steps": 10, "device": "cpu", "push_to_hub": False,
    "normalization_mapping": {"VISUAL": "MEAN_STD", "STATE": "MIN_MAX", "ENV": "MIN_MAX", "ACTION": "MIN_MAX"},
}
# IQL from torchrl (policies/iql), the offline-RL peer: a value function learnt from the same demonstrations, with
# the IQL paper's defaults (configuration_iql.py).
PEER_VARIANTS = {"diffusion": ("diffusion", DIFFUSION_FIELDS), "iql": ("iql", {})}  # variant -> (type, fields)
# Diffusion's batch, as in LeRobot's Diffusion examples (its UNet costs about 25x VINS's networks per sample).
PEER_BATCH_SIZES = {"diffusion": 64}
PEER_METHODS = {"Diffusion Policy": ("diffusion", {}, False), "IQL (torchrl)": ("iql", {}, False)}
# variant -> (the module it imports, how to install it): --peers checks these before any work
PEER_PACKAGES = {"diffusion": ("diffusers", "pip install 'lerobot[diffusion]==0.4.4'"),
                 "iql": ("torchrl", "pip install 'lerobot_policy_vins[peers]' (torchrl==0.13.3)")}


@dataclass
class Profile:
    seeds: int = 5  # training seeds per (dataset, method)
    trials: int = 500  # evaluation episodes per learned-model method and seed
    oracle_trials: int = 20  # evaluation episodes per oracle-model method and seed
    k_oracle: int = 16  # candidates scored by the simulator (about 1 ms each)
    steps: int = 20000  # training steps
    batch_size: int = 256
    eval_freq: int = 5000  # stopping rule: validate every eval_freq steps, keep the best (0: the last checkpoint)
    eval_episodes: int = 100  # validation episodes per point of the stopping rule
    perturb_demos: int = 100  # the Push and Pick datasets tested under perturbation
    perturb_seeds: int = 3  # training seeds (the first ones) also evaluated under every perturbation
    perturb_trials: int = 200  # episodes per perturbation point and seed
    demo_counts: tuple = (10, 25, 50)  # more points of the demo-count curves (100 and 200 are the tables')
    demo_seeds: int = 3  # training seeds per extra demo-count point
    demo_trials: int = 300  # evaluation episodes per extra demo-count point and seed

    def check(self) -> None:
        """A ValueError naming the problem before any work: every interval needs two seeds."""
        for name in ("seeds", "trials", "oracle_trials", "k_oracle", "steps", "batch_size", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name} must be >= 1, got {getattr(self, name)}")
        if self.seeds < 2:
            raise ValueError(f"--seeds {self.seeds}: a 95% interval over training seeds needs at least 2")
        if self.perturb_seeds and not 2 <= self.perturb_seeds <= self.seeds:
            raise ValueError(f"--perturb_seeds {self.perturb_seeds}: pick 0 (none) or 2..--seeds ({self.seeds})")
        if self.demo_counts and self.demo_seeds < 2:
            raise ValueError(f"--demo_seeds {self.demo_seeds}: a 95% interval over training seeds needs at least 2")
        if min(self.eval_freq, self.perturb_trials, self.demo_trials) < 0 or any(n < 1 for n in self.demo_counts):
            raise ValueError("--eval_freq, --perturb_trials, --demo_trials and --demo_counts must be positive")
        if self.eval_freq and self.steps % self.eval_freq:
            raise ValueError(f"--steps {self.steps} is not a multiple of --eval_freq {self.eval_freq}: the stopping"
                             " rule validates at the last step too")


STANDARD = Profile()
# The smoke-test profile: short training, the last checkpoint, few episodes.
QUICK = Profile(seeds=3, trials=100, steps=3000, eval_freq=0, perturb_seeds=2, perturb_trials=50,
                demo_counts=(10, 25, 50), demo_seeds=2, demo_trials=100)
FULL = Profile(seeds=10, trials=2000, oracle_trials=2000, k_oracle=64, perturb_seeds=10, perturb_trials=500,
               demo_seeds=10, demo_trials=2000)
PROFILES = {"quick": QUICK, "standard": STANDARD, "full": FULL}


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
    # "tables" (Tables 1-2, perturbations), "demos" (a demo-count curve point), "peers" or "metaworld"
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
        if self.part == "metaworld":
            return [m for m in names if m in CURVE_METHODS] + [m for m, (v, _, _) in METAWORLD_EXTRA_METHODS.items()
                                                               if v == self.variant]
        if self.part == "demos":
            return [m for m in names if m in DEMO_CURVE_METHODS]
        return [m for m in names if m in TABLE1_METHODS + [MARGIN_METHOD]] if self.task == "reach" else names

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
    """The demonstrations, made once (seed 0) before any job starts; existing ones are kept."""
    for task, n in datasets:
        for regime in regimes:
            out = dataset_path(root, task, n, regime)
            if not out.exists():
                make_demos(DemoConfig(task=task, n=n, seed=0, noise=REGIMES[regime], out=out), progress=False)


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


def episode_outcomes(out_dir: Path) -> dict:
    """Every episode's outcome, in evaluation-seed order, as '0'/'1' strings (for paired differences)."""
    records = [json.loads(line) for line in (out_dir / "records.jsonl").read_text().splitlines()]
    return {"first_seed": records[0]["seed"] if records else None,
            "success": "".join("01"[r["success"]] for r in records),
            "final_success": "".join("01"[r["final_success"]] for r in records)}


def _method_dir(method: str) -> str:
    return method.replace(" ", "_").replace("/", "")


def missing_methods(job: Job) -> list[str]:
    """The job's methods its finished result lacks (all of them when there is no result)."""
    if not job.result_path.exists():
        return job.methods()
    done = json.loads(job.result_path.read_text())["methods"]
    return [m for m in job.methods() if m not in done]


def run_job(job: Job) -> dict:
    """Train one variant with one seed (the expert: none), evaluate its methods, write the job's raw result.

    A finished result that lacks some of the job's methods (a method added to the study since) gets only those
    evaluated, on its own checkpoint when that is still there; otherwise the job is trained again."""
    profile = Profile(**job.profile)
    data = dataset_path(Path(job.root), job.task, job.n_demos, job.regime)
    run_dir = job.run_dir
    previous = json.loads(job.result_path.read_text()) if job.result_path.exists() else None
    if previous is not None and job.variant != "expert":
        checkpoint = Path(next(iter(previous["methods"].values()))["policy_path"]) if previous["methods"] else None
        if checkpoint is not None and (checkpoint / "model.safetensors").is_file():
            todo = missing_methods(job)
            methods, perturbed, seconds = evaluate_methods(job, profile, checkpoint, data, run_dir, todo)
            previous["methods"].update(methods)
            previous.setdefault("perturbed", {}).update(perturbed)
            for part, value in seconds.items():
                previous["seconds"][part] = previous["seconds"].get(part, 0.0) + value
            previous.setdefault("added_methods", {}).update({m: git_commit() for m in todo})
            write_json(job.result_path, previous)
            return previous
    seconds = {"training": 0.0, "validation and checkpoints": 0.0}
    trained, checkpoint = None, None
    start = time.perf_counter()
    if job.variant != "expert":
        policy_type, fields = {**VARIANTS, **PEER_VARIANTS}[job.variant]
        batch_size = PEER_BATCH_SIZES.get(job.variant, profile.batch_size)
        trained = train_policy(data, run_dir, policy_type, fields, replace(profile, batch_size=batch_size), job.seed)
        chosen = "best" if trained.best_step is not None else "last"
        checkpoint = run_dir / "checkpoints" / chosen / "pretrained_model"
        seconds["training"] = trained.seconds
        seconds["validation and checkpoints"] = time.perf_counter() - start - trained.seconds
    else:
        shutil.rmtree(run_dir, ignore_errors=True)
    methods, perturbed, eval_seconds = evaluate_methods(job, profile, checkpoint, data, run_dir, job.methods())
    result = {"job": {k: v for k, v in asdict(job).items() if k != "root"}, "git_commit": git_commit(),
              "train_seconds": trained.seconds if trained else 0.0,
              "train_losses": trained.last_logs if trained else {},
              "best_step": trained.best_step if trained else None, "trained_steps": trained.steps if trained else 0,
              "seconds": {**seconds, **eval_seconds},
              "methods": methods, "perturbed": perturbed}
    write_json(job.result_path, result)
    return result


def evaluate_methods(job: Job, profile: Profile, checkpoint: Path | None, data: Path, run_dir: Path,
                     names: list[str]) -> tuple[dict, dict, dict]:
    """Evaluate the named methods of a job (unperturbed, and at its perturbation points): the summaries with
    every episode's outcome, the perturbed summaries, and the seconds spent on each."""
    from vins_lerobot.eval.evaluate import EvalRequest, evaluate
    from vins_lerobot.eval.perturb import Perturbation

    methods, perturbed = {}, {}
    seconds = {"evaluation": 0.0, "perturbation": 0.0}
    for method in names:
        _, overrides, oracle = {**METHODS, **PEER_METHODS, **METAWORLD_EXTRA_METHODS}.get(method, (None, {}, False))
        overrides = {k: (profile.k_oracle if v == "K_ORACLE" else v) for k, v in overrides.items()}
        points = [None] + (job.perturbations() if method in CURVE_METHODS + [EXPERT, *PEER_METHODS] else [])
        for point in points:
            tic = time.perf_counter()
            perturbation = Perturbation(*point) if point else None
            out_dir = run_dir / "eval" / _method_dir(method)
            if perturbation is not None:
                out_dir = out_dir.with_name(f"{out_dir.name}_{perturbation.kind}_{perturbation.magnitude:g}")
            summary = evaluate(EvalRequest(checkpoint, task=job.task, oracle=oracle, overrides=overrides, workers=1,
                                           n_episodes=(profile.oracle_trials if oracle else
                                                       profile.perturb_trials if perturbation else job.trials),
                                           dataset_root=data, out_dir=out_dir, perturbation=perturbation,
                                           expert=job.variant == "expert"), progress=False)
            summary["episodes"] = episode_outcomes(out_dir)
            if perturbation is None:
                methods[method] = summary
            else:
                perturbed.setdefault(method, []).append(summary)
            seconds["perturbation" if perturbation else "evaluation"] += time.perf_counter() - tic
    return methods, perturbed, seconds


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
