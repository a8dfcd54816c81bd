"""The case a user meets first: a state dataset written by someone else, trained with no policy flags and no env.

The study's own Meta-World demonstrations are re-saved with LeRobot's `LeRobotDataset.create` as a user would
write them: one generic `observation.state` (the env's state features concatenated, no names), the action label
(what was commanded; with action noise the robot executed it perturbed), no robot_type, no provenance, no reward or success column, and each episode cut at its first
success. A policy trained on it knows no env and no preset; it is evaluated in the task's env through a
preprocessor that lays the env's observation out the same way.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from vins_lerobot.envs.metaworld import FAMILY
from vins_lerobot.policies.transitions import EPISODE_INDEX, SUCCESS, read_columns

FOREIGN_STATE = "observation.state"
FOREIGN_REPO_ID = "user/foreign"
STATE_PARTS = ("observation.state", "observation.environment_state")  # what the generic state concatenates


def state_parts(src: Path) -> list[str]:
    """The observation features of a make_demos dataset that the generic state concatenates, in order."""
    features = json.loads((Path(src) / "meta" / "info.json").read_text())["features"]
    return [k for k in STATE_PARTS if k in features]


def write_foreign_dataset(src: Path, out: Path) -> Path:
    """Re-save `src` (a make_demos dataset) as a foreign one at `out` (written beside it, then renamed)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vins_lerobot.atomic import writing_folder

    parts = state_parts(src)
    info = json.loads((Path(src) / "meta" / "info.json").read_text())
    keys = [*parts, "action", EPISODE_INDEX, SUCCESS]
    columns = read_columns(Path(src), ["index", *keys])
    state = np.concatenate([columns[k].reshape(len(columns["index"]), -1) for k in parts], axis=1).astype(np.float32)
    action = columns["action"].reshape(len(state), -1).astype(np.float32)
    features = {FOREIGN_STATE: {"dtype": "float32", "shape": (state.shape[1],), "names": None},
                "action": {"dtype": "float32", "shape": (action.shape[1],), "names": None}}
    episode, success = columns[EPISODE_INDEX].reshape(-1), columns[SUCCESS].reshape(-1).astype(bool)
    with writing_folder(out) as partial:
        ds = LeRobotDataset.create(FOREIGN_REPO_ID, info["fps"], features, root=partial, use_videos=False)
        for e in np.unique(episode):
            rows = np.flatnonzero(episode == e)
            hits = np.flatnonzero(success[rows])
            rows = rows[: hits[0] + 1] if len(hits) else rows  # the demonstration stops at success
            for r in rows:
                ds.add_frame({FOREIGN_STATE: state[r], "action": action[r], "task": "demonstration"})
            ds.save_episode()
        ds.finalize()
    return Path(out)


def foreign_preprocessor(preprocessor, parts: list[str]):
    """The env's observation batch laid out as the foreign dataset's state, then the policy's own preprocessor."""
    def pre(batch: dict) -> dict:
        return preprocessor({FOREIGN_STATE: torch.cat([batch[k].reshape(len(batch[k]), -1) for k in parts], dim=-1)})
    return pre


def evaluate_foreign(policy_path: Path, task, seeds: list[int], parts: list[str], batch: int = 10) -> list:
    """Episode records of a policy trained on a foreign dataset, rolled out in `task`'s env on `seeds`."""
    from vins_lerobot.checkpoints import load_policy
    from vins_lerobot.envs.tasks import make_env
    from vins_lerobot.eval.rollout import PolicyActor, run_episodes

    policy, pre, post = load_policy(policy_path)
    torch.set_num_threads(1)
    envs = [make_env(task) for _ in range(batch)]
    try:
        return run_episodes(PolicyActor(policy, foreign_preprocessor(pre, parts), post), task, seeds, envs=envs)
    finally:
        for env in envs:
            env.close()


FOREIGN_STEPS = 5000  # the Meta-World profile's training steps (256 passes over 10 demonstrations' frames)
FOREIGN_TYPES = ("bc", "vins")
FOREIGN_METHODS = {"bc": "BC", "vins": "VINS"}


@dataclass(frozen=True)
class ForeignJob:
    """One (task, regime, policy type, training seed) on the foreign copy of the Meta-World study's dataset."""
    task: str  # "metaworld/push-v3"
    regime: str
    variant: str  # a policy type of FOREIGN_TYPES, trained with no policy flags
    seed: int
    root: str  # this part's folder
    source_root: str  # the Meta-World study's folder, whose datasets are re-saved
    trials: int = 50
    steps: int = FOREIGN_STEPS

    @property
    def dataset(self) -> str:
        return f"foreign_{self.task.removeprefix('metaworld/')}_{self.regime}"

    @property
    def source(self) -> Path:
        from vins_lerobot.study.jobs import dataset_path

        return dataset_path(Path(self.source_root), self.task, 10, self.regime)

    @property
    def data(self) -> Path:
        return Path(self.root) / "datasets" / self.dataset

    @property
    def result_path(self) -> Path:
        return Path(self.root) / "raw" / self.dataset / self.variant / f"seed{self.seed}.json"

    @property
    def run_dir(self) -> Path:
        return Path(self.root) / "runs" / self.dataset / self.variant / f"seed{self.seed}"


def plan_foreign(root: Path, source_root: Path, tasks: list[str], regimes: list[str], seeds: int,
                 trials: int = 50, steps: int = FOREIGN_STEPS) -> list[ForeignJob]:
    """BC and VINS, seed by seed, every task, clean first."""
    return [ForeignJob(f"{FAMILY}/{task}", regime, variant, seed, str(root), str(source_root), trials, steps)
            for regime in regimes for seed in range(seeds) for task in tasks for variant in FOREIGN_TYPES]


def stale_foreign_results(jobs: list[ForeignJob]) -> list[Path]:
    """Finished results made with other evaluation episodes or training steps than their job's (a table would mix
    the two)."""
    def made_otherwise(job: ForeignJob) -> bool:
        recorded = json.loads(job.result_path.read_text())["job"]
        return (recorded.get("trials"), recorded.get("steps")) != (job.trials, job.steps)

    return [job.result_path for job in jobs if job.result_path.exists() and made_otherwise(job)]


def make_foreign_datasets(jobs: list[ForeignJob]) -> None:
    """The study's demonstrations (made where missing) and their foreign copies, once each."""
    from vins_lerobot.data.demos import DemoConfig, make_demos
    from vins_lerobot.study.settings import REGIMES

    for job in {j.dataset: j for j in jobs}.values():
        if not job.source.exists():
            make_demos(DemoConfig(task=job.task, n=10, seed=0, noise=REGIMES[job.regime], out=job.source),
                       progress=False)
        if not job.data.exists():
            write_foreign_dataset(job.source, job.data)


def run_foreign_job(job: ForeignJob) -> dict:
    """Train the job's policy type with no policy flags on the foreign dataset (the last checkpoint: no env is known,
    so nothing validates) and evaluate it on the Meta-World study's evaluation seeds; writes the job's result."""
    import time

    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig

    from vins_lerobot.atomic import write_json
    from vins_lerobot.data.demos import dataset_seeds
    from vins_lerobot.envs.tasks import get_task
    from vins_lerobot.eval.rollout import episode_outcomes
    from vins_lerobot.seeds import evaluation_seeds
    from vins_lerobot.study.jobs import git_commit, policy_config, search_record
    from vins_lerobot.training.in_memory import train

    shutil.rmtree(job.run_dir, ignore_errors=True)  # an interrupted job starts over
    torch.set_num_threads(1)
    tic = time.perf_counter()
    cfg = TrainPipelineConfig(dataset=DatasetConfig(repo_id=FOREIGN_REPO_ID, root=str(job.data)),
                              policy=policy_config(job.variant, {}), output_dir=job.run_dir, steps=job.steps,
                              batch_size=256, save_freq=job.steps, num_workers=0, eval_freq=0, seed=job.seed)
    trained = train(cfg, progress=False)
    train_seconds = time.perf_counter() - tic
    checkpoint = job.run_dir / "checkpoints" / "last" / "pretrained_model"
    tic = time.perf_counter()
    records = evaluate_foreign(checkpoint, get_task(job.task), evaluation_seeds(job.trials, dataset_seeds(job.source)),
                               state_parts(job.source))
    summary = {"success_rate": float(np.mean([r.success for r in records])),
               "final_success_rate": float(np.mean([r.final_success for r in records])),
               "episodes": episode_outcomes(records), "policy_path": str(checkpoint)}
    result = {"job": {k: v for k, v in asdict(job).items() if k not in ("root", "source_root")},
              "git_commit": git_commit(), "train_losses": trained.last_logs,
              "seconds": {"training": train_seconds, "evaluation": time.perf_counter() - tic},
              "methods": {FOREIGN_METHODS[job.variant]: summary}}
    if job.variant == "vins":
        result["search"] = search_record(checkpoint)
    write_json(job.result_path, result)
    return result


def write_foreign(root: Path, out_dir: Path, header: str, tasks: list[str], regimes: tuple[str, ...]) -> list[Path]:
    """results/foreign.md: BC and VINS per task and regime, VINS - BC paired, and the mean over tasks."""
    from vins_lerobot.atomic import write_text
    from vins_lerobot.study.markdown import markdown_table
    from vins_lerobot.study.metaworld import MEASURES, SEARCHES, collect_results, rate
    from vins_lerobot.study.stats import difference, mean_of_differences

    results = [json.loads(p.read_text()) for p in sorted((Path(root) / "raw").glob("foreign_*/*/seed*.json"))]
    table = collect_results(results)
    lines = [header, ""]
    for regime in regimes:
        lines += [f"## {regime.capitalize()} demonstrations", ""]
        shown = [t for t in tasks if all((regime, t, m) in table for m in FOREIGN_METHODS.values())]
        if not shown:
            lines += [f"No finished {regime} jobs yet.", ""]
            continue
        for measure, label in MEASURES.items():
            body, diffs = [], []
            for task in shown:
                vins, bc = table[(regime, task, "VINS")][measure], table[(regime, task, "BC")][measure]
                d = difference(vins, bc)
                common = sorted(set(vins) & set(bc))
                diffs.append(np.stack([vins[s][:d.n_episodes] - bc[s][:d.n_episodes] for s in common]))
                searches = table.get((regime, task, SEARCHES), {})
                body.append([task, f"{d.n_seeds} x {d.n_episodes}", f"{sum(searches.values())} of {len(searches)}",
                             f"{rate(table[(regime, task, 'BC')], measure):.0f}",
                             f"{rate(table[(regime, task, 'VINS')], measure):.0f}", d.cell(), d.verdict])
            if len(shown) > 1:
                m = mean_of_differences(diffs)
                body.append([f"**mean over {len(shown)} tasks**", "", "",
                             *(f"{np.mean([rate(table[(regime, t, k)], measure) for t in shown]):.0f}"
                               for k in ("BC", "VINS")), m.cell(), m.verdict])
            lines += [f"**Success {label}** (%, mean over training seeds; VINS - BC paired by seed and episode, 95%"
                      " interval)", "", *markdown_table(["task", "seeds x episodes", f"{SEARCHES} (seeds)", "BC",
                                                         "VINS", "VINS - BC", "verdict"], body), ""]
    md = Path(out_dir) / "foreign.md"
    write_text(md, "\n".join(lines).rstrip() + "\n")
    return [md]
