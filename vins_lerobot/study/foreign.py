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
from pathlib import Path

import numpy as np
import torch

from vins_lerobot.policies.transitions import EPISODE_INDEX, EXECUTED_ACTION, SUCCESS, read_columns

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

    parts = state_parts(src)
    info = json.loads((Path(src) / "meta" / "info.json").read_text())
    keys = [*parts, "action", EPISODE_INDEX, SUCCESS]
    columns = read_columns(Path(src), ["index", *keys])
    state = np.concatenate([columns[k].reshape(len(columns["index"]), -1) for k in parts], axis=1).astype(np.float32)
    action = columns["action"].reshape(len(state), -1).astype(np.float32)
    features = {FOREIGN_STATE: {"dtype": "float32", "shape": (state.shape[1],), "names": None},
                "action": {"dtype": "float32", "shape": (action.shape[1],), "names": None}}
    partial = Path(out).with_name(Path(out).name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    ds = LeRobotDataset.create(FOREIGN_REPO_ID, info["fps"], features, root=partial, use_videos=False)
    episode, success = columns[EPISODE_INDEX].reshape(-1), columns[SUCCESS].reshape(-1).astype(bool)
    for e in np.unique(episode):
        rows = np.flatnonzero(episode == e)
        hits = np.flatnonzero(success[rows])
        rows = rows[: hits[0] + 1] if len(hits) else rows  # the demonstration stops at success
        for r in rows:
            ds.add_frame({FOREIGN_STATE: state[r], "action": action[r], "task": "demonstration"})
        ds.save_episode()
    ds.finalize()
    shutil.rmtree(out, ignore_errors=True)
    partial.rename(out)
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
    from vins_lerobot.eval.rollout import run_episodes

    policy, pre, post = load_policy(policy_path)
    torch.set_num_threads(1)
    envs = [make_env(task) for _ in range(batch)]
    try:
        records = []
        for i in range(0, len(seeds), batch):
            records += run_episodes(policy, foreign_preprocessor(pre, parts), post, task, seeds[i:i + batch], envs=envs)
        return records
    finally:
        for env in envs:
            env.close()


FOREIGN_STEPS = 5000  # the Meta-World profile's training steps (256 passes over 10 demonstrations' frames)


def run_foreign_job(task_name: str, regime: str, policy_type: str, seed: int, root: Path, trials: int = 50,
                    steps: int = FOREIGN_STEPS, batch_size: int = 256) -> dict:
    """Train `policy_type` with no policy flags on the foreign copy of the study's dataset (the last checkpoint:
    no env, so no validation) and evaluate it on the study's evaluation seeds; the result is written to
    root/raw/foreign/<task>_<regime>/<type>/seed<k>.json."""
    import time

    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig

    from vins_lerobot.atomic import write_json
    from vins_lerobot.data.demos import DemoConfig, dataset_seeds, make_demos
    from vins_lerobot.envs.tasks import get_task
    from vins_lerobot.seeds import evaluation_seeds
    from vins_lerobot.study.jobs import dataset_path, git_commit, policy_config
    from vins_lerobot.study.records import episode_outcomes
    from vins_lerobot.study.settings import REGIMES
    from vins_lerobot.training.in_memory import train

    task = get_task(task_name)
    name = f"{task.name}_{regime}"
    result_path = Path(root) / "raw" / "foreign" / name / policy_type / f"seed{seed}.json"
    if result_path.exists():
        return json.loads(result_path.read_text())
    src = dataset_path(Path(root), task_name, 10, regime)
    if not src.exists():
        make_demos(DemoConfig(task=task_name, n=10, seed=0, noise=REGIMES[regime], out=src), progress=False)
    data = Path(root) / "datasets" / f"foreign_{name}"
    if not data.exists():
        write_foreign_dataset(src, data)
    run_dir = Path(root) / "runs" / "foreign" / name / policy_type / f"seed{seed}"
    shutil.rmtree(run_dir, ignore_errors=True)
    torch.set_num_threads(1)
    tic = time.perf_counter()
    cfg = TrainPipelineConfig(dataset=DatasetConfig(repo_id=FOREIGN_REPO_ID, root=str(data)),
                              policy=policy_config(policy_type, {}), output_dir=run_dir, steps=steps,
                              batch_size=batch_size, save_freq=steps, num_workers=0, eval_freq=0, seed=seed)
    trained = train(cfg, progress=False)
    train_seconds = time.perf_counter() - tic
    checkpoint = run_dir / "checkpoints" / "last" / "pretrained_model"
    tic = time.perf_counter()
    records = evaluate_foreign(checkpoint, task, evaluation_seeds(trials, dataset_seeds(src)), state_parts(src))
    policy_json = json.loads((checkpoint / "config.json").read_text())
    result = {"job": {"task": task_name, "regime": regime, "type": policy_type, "seed": seed, "steps": steps,
                      "trials": trials}, "git_commit": git_commit(),
              "train_losses": trained.last_logs, "seconds": {"training": train_seconds,
                                                              "evaluation": time.perf_counter() - tic},
              "search": {k: policy_json.get(k) for k in ("search", "search_chosen", "search_reason")},
              "success_rate": float(np.mean([r.success for r in records])),
              "final_success_rate": float(np.mean([r.final_success for r in records])),
              "episodes": episode_outcomes(records)}
    write_json(result_path, result)
    return result
