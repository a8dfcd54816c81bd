"""The paper's study on our demonstrations: Table 1 (BC vs VINS) and Table 2 (ablations).

A job is one (dataset, variant, training seed): train the variant, then evaluate every method built
on it (VINS, VINS w/o BC and the oracle-model rows all use the same trained vins policy). Each job
writes `raw/<dataset>/<variant>/seed<k>.json` atomically; finished jobs are skipped on a rerun.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import asdict, dataclass, field
from pathlib import Path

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
}
TABLE1_METHODS = ["BC", "VINS"]
PAPER = {  # success %, mean and std over 10 seeds (Luo et al. 2020, Tables 1-2)
    "BC": {"reach_10": (98.6, 0.1), "pick_100": (66.8, 1.1), "pick_200": (82.0, 0.8), "push_100": (37.3, 1.1), "push_200": (51.3, 0.6)},
    "VINS": {"reach_10": (99.3, 0.1), "pick_100": (75.7, 1.0), "pick_200": (84.0, 0.5), "push_100": (44.0, 1.5), "push_200": (55.2, 0.7)},
    "VINS w/o BC (a0 = 0)": {"pick_100": (28.5, 1.1), "pick_200": (43.6, 1.2), "push_100": (14.3, 0.5), "push_200": (24.9, 1.3)},
    "VINS w/ oracle model w/o BC": {"pick_100": (51.4, 1.4), "pick_200": (62.3, 1.1), "push_100": (40.7, 1.4), "push_200": (42.9, 1.3)},
    "VINS w/ oracle model": {"pick_100": (76.3, 1.4), "pick_200": (87.0, 0.7), "push_100": (48.7, 1.2), "push_200": (63.8, 1.3)},
    "VINS w/o negative sampling": {"pick_100": (48.5, 2.1), "pick_200": (71.6, 0.9), "push_100": (29.3, 1.2), "push_200": (38.7, 1.5)},
}


@dataclass
class Profile:
    seeds: int = 3  # training seeds per (dataset, method)
    trials: int = 100  # evaluation episodes per learned-model method and seed
    oracle_trials: int = 20  # evaluation episodes per oracle-model method and seed
    k_oracle: int = 16  # candidates scored by the simulator (about 1 ms each)
    steps: int = 3000  # training steps
    batch_size: int = 256


QUICK = Profile()
FULL = Profile(seeds=10, trials=2000, oracle_trials=2000, k_oracle=64, steps=20000)


@dataclass(frozen=True)
class Job:
    task: str
    n_demos: int
    regime: str
    variant: str
    seed: int
    root: str  # the study's output folder
    profile: dict = field(hash=False, compare=False, default_factory=dict)

    @property
    def dataset(self) -> str:
        return f"{self.task}_{self.n_demos}_{self.regime}"

    @property
    def result_path(self) -> Path:
        return Path(self.root) / "raw" / self.dataset / self.variant / f"seed{self.seed}.json"

    def methods(self) -> list[str]:
        names = [m for m, (v, _, _) in METHODS.items() if v == self.variant]
        return [m for m in names if m in TABLE1_METHODS] if self.task == "reach" else names


def dataset_path(root: Path, task: str, n: int, regime: str) -> Path:
    return Path(root) / "datasets" / f"fetch_{task}_{n}_{regime}"


def make_study_datasets(root: Path, datasets: list[tuple[str, int]], regimes: list[str]) -> None:
    """The demonstrations, made once (seed 0) before any job starts; existing ones are kept."""
    for task, n in datasets:
        for regime in regimes:
            out = dataset_path(root, task, n, regime)
            if not out.exists():
                make_demos(DemoConfig(task=task, n=n, seed=0, noise=REGIMES[regime], out=out), progress=False)


def plan(root: Path, datasets: list[tuple[str, int]], regimes: list[str], profile: Profile) -> list[Job]:
    jobs = []
    for task, n in datasets:
        for regime in regimes:
            for variant in VARIANTS:
                if task == "reach" and variant == "vins_no_ns":
                    continue  # Table 2 has no Reach column
                for seed in range(profile.seeds):
                    jobs.append(Job(task, n, regime, variant, seed, str(root), asdict(profile)))
    return jobs


def train_policy(data: Path, run_dir: Path, policy_type: str, fields: dict, profile: Profile, seed: int):
    """Train one policy on a study dataset into run_dir (from scratch); returns the TrainResult."""
    import torch
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig

    from vins_lerobot.policies.bc.configuration_bc import BcConfig
    from vins_lerobot.policies.vins.configuration_vins import VinsConfig
    from vins_lerobot.training.in_memory import train

    if not (data / "meta" / "info.json").is_file():  # LeRobotDataset would go to the Hugging Face Hub instead
        raise FileNotFoundError(f"no LeRobot dataset at {data}; make it with pipelines/make_demos.py or rerun the study")
    torch.set_num_threads(1)
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    config_class = {"bc": BcConfig, "vins": VinsConfig}[policy_type]
    shutil.rmtree(run_dir, ignore_errors=True)  # an interrupted job starts over
    cfg = TrainPipelineConfig(
        dataset=DatasetConfig(repo_id=f"local/{data.name}", root=str(data)), policy=config_class(**fields),
        output_dir=run_dir, steps=profile.steps, batch_size=profile.batch_size, save_freq=profile.steps,
        num_workers=0, eval_freq=0, seed=seed,
    )
    return train(cfg, progress=False)


def write_json_atomic(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def run_job(job: Job) -> dict:
    """Train one variant with one seed, evaluate its methods, write the job's raw result."""
    from vins_lerobot.eval.evaluate import EvalRequest, evaluate

    profile = Profile(**job.profile)
    data = dataset_path(Path(job.root), job.task, job.n_demos, job.regime)
    run_dir = Path(job.root) / "runs" / job.dataset / job.variant / f"seed{job.seed}"
    policy_type, fields = VARIANTS[job.variant]
    trained = train_policy(data, run_dir, policy_type, fields, profile, job.seed)
    checkpoint = run_dir / "checkpoints" / "last" / "pretrained_model"
    methods = {}
    for method in job.methods():
        _, overrides, oracle = METHODS[method]
        overrides = {k: (profile.k_oracle if v == "K_ORACLE" else v) for k, v in overrides.items()}
        summary = evaluate(EvalRequest(checkpoint, task=job.task, oracle=oracle, overrides=overrides, workers=1,
                                       n_episodes=profile.oracle_trials if oracle else profile.trials,
                                       out_dir=run_dir / "eval" / method.replace(" ", "_").replace("/", "")),
                           progress=False)
        methods[method] = summary
    result = {"job": {k: v for k, v in asdict(job).items() if k != "root"}, "train_seconds": trained.seconds,
              "train_losses": trained.last_logs, "methods": methods}
    write_json_atomic(job.result_path, result)
    return result


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
