"""Evaluation of a checkpoint in MuJoCo: paired seeds disjoint from the demonstrations, batched
episodes on every core, per-episode records and a summary with a 95% confidence interval."""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from vins_lerobot.atomic import PARTIAL_TAG, replace_folder, sibling
from vins_lerobot.checkpoints import (
    PEER_POLICY_TYPES,
    POLICY_TYPES,
    CheckpointError,
    check_checkpoint,
    check_policy_matches_task,
    checkpoint_dataset_root,
    load_policy,
    policy_config,
    recorded_seeds,
    trained_env,
)
from vins_lerobot.cli import as_completed
from vins_lerobot.data.check import IncompleteDatasetError, dataset_env_id
from vins_lerobot.data.demos import dataset_seeds
from vins_lerobot.envs.tasks import get_task
from vins_lerobot.eval.perturb import Perturbation
from vins_lerobot.eval.rollout import OUTCOMES, EpisodeRecord, ExpertActor, PolicyActor, run_episodes
from vins_lerobot.experts import make_expert
from vins_lerobot.seeds import EVAL_SEED_STREAM, evaluation_seeds

BATCH_ENVS = 10  # episodes stepped together; fixed, so results do not depend on the number of workers


class EvalError(ValueError):
    """A bad evaluation request, found before any episode runs."""


@dataclass
class EvalRequest:
    policy_path: Path | None  # None with expert=True
    task: str | None = None  # default: the task of the checkpoint's dataset
    n_episodes: int = 500
    oracle: bool = False  # score candidates with the simulator (vins only)
    overrides: dict = field(default_factory=dict)  # eval-time policy options, e.g. {"use_bc_prior": False}
    dataset_root: Path | None = None  # default: the checkpoint's training dataset
    workers: int | None = None  # default: every core
    out_dir: Path | None = None  # where records.jsonl and summary.json go
    seed_stream: int = EVAL_SEED_STREAM  # VALIDATION_SEED_STREAM for tuning
    perturbation: Perturbation | None = None  # a disturbance mid-episode (eval/perturb.py)
    expert: bool = False  # roll out the task's scripted expert instead of a policy (the reference row)


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95% Wilson score interval of a success rate."""
    if n == 0:
        return (0.0, 0.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def resolve(request: EvalRequest):
    """Checks that need no rollout; returns (task, seeds, dataset root or None)."""
    if request.n_episodes <= 0:
        raise EvalError(f"--eval.n_episodes must be positive, got {request.n_episodes}")
    if request.expert:
        if request.oracle or request.overrides:
            raise EvalError("the scripted expert takes no --oracle_model or --policy.<field> options")
        root = request.dataset_root  # optional: its seeds are left out, as for the policies trained on it
        if root is None and request.task is None:
            raise EvalError("--expert needs --env (or --dataset.root, whose task it then uses)")
    else:
        if request.policy_path is None:
            raise EvalError("pass --policy.path (a pretrained_model folder) or --expert")
        try:
            config = check_checkpoint(Path(request.policy_path), POLICY_TYPES + PEER_POLICY_TYPES)
        except CheckpointError as e:
            raise EvalError(str(e)) from None
        root = request.dataset_root or checkpoint_dataset_root(Path(request.policy_path))
    recorded = None if request.expert else recorded_seeds(Path(request.policy_path))
    if (request.dataset_root is None and recorded is not None and root is not None
            and not (Path(root) / "meta/info.json").is_file()):
        root = None  # the training dataset is gone: the checkpoint's own record of its env and seeds serves
    if root is not None and not (Path(root) / "meta/info.json").is_file():
        raise EvalError(f"cannot read the demonstration seeds: no dataset at {root}; pass --dataset.root")
    if root is None and not request.expert and recorded is None:
        raise EvalError("cannot read the demonstration seeds: the checkpoint names no dataset; pass --dataset.root")
    try:
        if request.expert or request.dataset_root is not None:  # the task of the dataset named
            env_id = dataset_env_id(root) if root is not None else None
        else:
            env_id = trained_env(Path(request.policy_path))[0]
    except IncompleteDatasetError as e:
        raise EvalError(str(e)) from None
    try:
        task = get_task(request.task or env_id or "")
    except ValueError as e:
        raise EvalError(str(e)) from None
    if request.workers is not None and request.workers < 1:
        raise EvalError(f"--workers must be >= 1 (default: every core), got {request.workers}")
    if not request.expert:
        try:
            check_policy_matches_task(config, task, Path(request.policy_path))
        except CheckpointError as e:
            raise EvalError(str(e)) from None
        try:
            policy_config(request.policy_path, request.overrides)
        except ValueError as e:
            raise EvalError(f"--policy.<field>: {e}") from None
        if request.oracle and config.get("type") != "vins":
            raise EvalError("--oracle_model needs a vins policy (it scores candidates with V)")
    if request.perturbation is not None:
        try:
            request.perturbation.check(task)
        except ValueError as e:
            raise EvalError(str(e)) from None
    # Every dataset the checkpoint names is left out of the stream, whatever --dataset.root says.
    exclude = set(dataset_seeds(Path(root))) if root is not None else set()
    if recorded:
        exclude |= recorded
    own = None if request.expert else checkpoint_dataset_root(Path(request.policy_path))
    if own is not None and (Path(own) / "meta/info.json").is_file() and (root is None or Path(own) != Path(root)):
        exclude |= set(dataset_seeds(Path(own)))
    return task, evaluation_seeds(request.n_episodes, exclude, request.seed_stream), Path(root) if root else None


_WORKER_CACHE: dict = {}


def _run_batch(policy_path: str | None, overrides: dict, task_name: str, perturbation: dict | None,
               seeds: list[int], oracle: bool) -> list[dict]:
    """One batch of episodes in a worker process; the policy is loaded once per process (none: the expert)."""
    import torch

    torch.set_num_threads(1)
    perturb = Perturbation(**perturbation) if perturbation else None
    if policy_path is None:
        records = run_episodes(ExpertActor(make_expert(task_name)), get_task(task_name), seeds, perturbation=perturb)
        return [r.to_dict() for r in records]
    key = (policy_path, json.dumps(overrides, sort_keys=True))  # values may be lists
    if key not in _WORKER_CACHE:
        _WORKER_CACHE.clear()
        _WORKER_CACHE[key] = load_policy(policy_path, overrides)
    policy, pre, post = _WORKER_CACHE[key]
    records = run_episodes(PolicyActor(policy, pre, post, oracle), get_task(task_name), seeds, perturbation=perturb)
    return [r.to_dict() for r in records]


def summarise(records: list[EpisodeRecord], seconds: float) -> dict:
    n = len(records)
    wins = sum(r.success for r in records)
    final = sum(r.final_success for r in records)
    counts = Counter(r.outcome for r in records)
    return {
        "n_episodes": n,
        "success_rate": wins / n,
        "success_ci95": wilson_interval(wins, n),
        "final_success_rate": final / n,
        "final_success_ci95": wilson_interval(final, n),
        "mean_return": sum(r.episode_return for r in records) / n,
        "episodes_per_s": n / seconds if seconds > 0 else float("nan"),
        "outcomes": {k: counts.get(k, 0) for k in OUTCOMES},
    }


def evaluate(request: EvalRequest, progress: bool = True) -> dict:
    """Run the evaluation; returns the summary (also written to out_dir with the per-episode records)."""
    return evaluate_with_records(request, progress)[0]


def evaluate_with_records(request: EvalRequest, progress: bool = True) -> tuple[dict, list[EpisodeRecord]]:
    """`evaluate`, also returning every episode's record, in evaluation-seed order."""
    from tqdm import tqdm

    task, seeds, root = resolve(request)
    batches = [seeds[i:i + BATCH_ENVS] for i in range(0, len(seeds), BATCH_ENVS)]
    workers = max(1, min(request.workers or os.cpu_count() or 1, len(batches)))
    start = time.perf_counter()
    results: dict[int, list[dict]] = {}
    bar = tqdm(total=len(seeds), desc=f"eval {task.env_id}", unit="ep", disable=not progress, dynamic_ncols=True)
    wins = done = 0
    args = (None if request.expert else str(request.policy_path), dict(request.overrides), task.env_id,
            request.perturbation.to_dict() if request.perturbation else None)
    if workers == 1:
        for i, b in enumerate(batches):
            results[i] = _run_batch(*args, b, request.oracle)
            wins, done = wins + sum(r["success"] for r in results[i]), done + len(b)
            bar.update(len(b))
            bar.set_postfix_str(f"success {wins / done:.1%}", refresh=False)
    else:
        import multiprocessing as mp

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("fork")) as pool:
            futures = {pool.submit(_run_batch, *args, b, request.oracle): i for i, b in enumerate(batches)}
            for future in as_completed(futures):
                i = futures[future]
                results[i] = future.result()
                wins, done = wins + sum(r["success"] for r in results[i]), done + len(batches[i])
                bar.update(len(batches[i]))
                bar.set_postfix_str(f"success {wins / done:.1%}", refresh=False)
    bar.close()
    seconds = time.perf_counter() - start
    records = [EpisodeRecord(**r) for i in range(len(batches)) for r in results[i]]
    summary = {
        "policy_path": None if request.expert else str(request.policy_path),
        "expert": request.expert,
        "env_id": task.env_id,
        "dataset_root": str(root) if root else None,
        "oracle_model": request.oracle,
        "overrides": request.overrides,
        "seed_stream": request.seed_stream,
        "perturbation": request.perturbation.to_dict() if request.perturbation else None,
        **summarise(records, seconds),
    }
    if request.out_dir is not None:
        write_results(Path(request.out_dir), records, summary)
    return summary, records


def write_results(out_dir: Path, records: list[EpisodeRecord], summary: dict) -> None:
    """records.jsonl and summary.json, committed together: written into a hidden copy of out_dir (with whatever
    else it holds), which then replaces it, so a reader or a kill finds the earlier pair or this one, never a mix."""
    out_dir = Path(out_dir).resolve() if os.path.islink(out_dir) else Path(out_dir)
    staged = sibling(out_dir, f"{PARTIAL_TAG}{os.getpid()}")
    shutil.rmtree(staged, ignore_errors=True)
    try:
        if out_dir.is_dir():
            shutil.copytree(out_dir, staged, symlinks=True)
        staged.mkdir(parents=True, exist_ok=True)
        (staged / "records.jsonl").write_text("".join(json.dumps(r.to_dict()) + "\n" for r in records))
        (staged / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        replace_folder(staged, out_dir)
    finally:
        shutil.rmtree(staged, ignore_errors=True)
