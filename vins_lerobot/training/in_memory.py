"""LeRobot training with the dataset held in memory: the same policies, batches and checkpoints as
`lerobot-train`, without per-item data loading (which is ~99% of stock training time on small MLPs).

The dataset is read once into tensors, stacked along the policy's delta indices exactly as
`LeRobotDataset` would (clamped to the episode, with `*_is_pad`), normalised once by the policy's own
preprocessor, and minibatches are drawn with `torch.randint` from the global RNG (so `--resume`
restores the sampling stream with LeRobot's saved RNG state).
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from lerobot.configs.train import TrainPipelineConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.optim.factory import make_optimizer_and_scheduler
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.utils.constants import ACTION, PRETRAINED_MODEL_DIR
from lerobot.utils.random_utils import set_seed
from lerobot.utils.train_utils import (
    get_step_checkpoint_dir,
    load_training_state,
    save_checkpoint,
)

from vins_lerobot.atomic import signals_held, write_text
from vins_lerobot.checkpoints import NON_FINITE_MARK
from vins_lerobot.data.features import EXECUTED_ACTION, REWARD
from vins_lerobot.disk import name_too_long, remove_if_empty
from vins_lerobot.locks import exclusive

OBS_PREFIX = "observation."
NOISE_RNG_STATE = "noise_rng_state.safetensors"  # a policy's own random stream, beside LeRobot's RNG states
BEST_CHECKPOINT_LINK = "best"  # checkpoints/best: the checkpoint with the highest validation success so far


@dataclass
class TrainResult:
    output_dir: Path
    policy: object  # the trained PreTrainedPolicy, in eval mode
    preprocessor: object
    postprocessor: object
    steps: int
    seconds: float  # wall time of the update loop
    last_logs: dict
    best_step: int | None = None  # the checkpoint checkpoints/best points to (None: no learning curve)


class TrainingError(RuntimeError):
    """Training cannot start or go on (bad dataset, non-finite loss)."""


def check_dataset_root(cfg: TrainPipelineConfig) -> Path:
    """The dataset must be a complete local LeRobot dataset: no Hub fallback, a clear error instead."""
    from vins_lerobot.data.check import IncompleteDatasetError, require_complete_dataset

    try:
        return require_complete_dataset(cfg.dataset.root)
    except IncompleteDatasetError as e:
        raise TrainingError(str(e)) from None


def episode_offsets(episode_index: torch.Tensor, offsets: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Row indices of frame t + o for each offset o, clamped to t's episode, and the padding mask."""
    n = len(episode_index)
    starts = torch.zeros(n, dtype=torch.long)
    ends = torch.zeros(n, dtype=torch.long)
    change = torch.nonzero(episode_index[1:] != episode_index[:-1]).flatten() + 1
    bounds = torch.cat([torch.tensor([0]), change, torch.tensor([n])])
    for lo, hi in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
        starts[lo:hi], ends[lo:hi] = lo, hi - 1
    rows = torch.arange(n)
    query = torch.stack([rows + o for o in offsets], dim=1)
    pad = (query < starts[:, None]) | (query > ends[:, None])
    return torch.maximum(torch.minimum(query, ends[:, None]), starts[:, None]), pad


def load_training_tensors(dataset: LeRobotDataset, policy_cfg) -> dict[str, torch.Tensor]:
    """Every frame of the dataset as the batch LeRobot's DataLoader would give for this policy config."""
    table = dataset.hf_dataset.with_format("torch")[:]
    episode_index = table["episode_index"]
    tensors: dict[str, torch.Tensor] = {}
    for key in dataset.meta.features:
        if key not in table or not isinstance(table[key], torch.Tensor):
            continue  # video features are not in the parquet table, text is no tensor (and no policy input)
        if table[key].dim() == 1 and tuple(dataset.meta.features[key].get("shape") or ()) == (1,):
            table[key] = table[key][:, None]  # a one-dim vector is stored as a scalar column: (N,) -> (N, 1)
        if key.startswith(OBS_PREFIX) and policy_cfg.observation_delta_indices is not None:
            offsets = policy_cfg.observation_delta_indices
        elif key == ACTION and policy_cfg.action_delta_indices is not None:
            offsets = policy_cfg.action_delta_indices
        elif key == REWARD and policy_cfg.reward_delta_indices is not None:
            offsets = policy_cfg.reward_delta_indices
        else:
            tensors[key] = table[key]
            continue
        rows, pad = episode_offsets(episode_index, list(offsets))
        tensors[key] = table[key][rows]
        tensors[f"{key}_is_pad"] = pad
    return tensors


def check_finite(tensors: dict[str, torch.Tensor]) -> None:
    """NaN or inf in a column would poison every update it reaches: named before any training step."""
    for key, values in tensors.items():
        if values.is_floating_point():
            bad = ~torch.isfinite(values.reshape(len(values), -1)).all(dim=1)
            if bad.any():
                raise TrainingError(f"the dataset's {key} holds NaN or inf (row {int(bad.nonzero()[0])}, and"
                                    f" {int(bad.sum()) - 1} more): fix or drop those frames before training")


def normalised_tensors(tensors: dict[str, torch.Tensor], preprocessor) -> dict[str, torch.Tensor]:
    """Run the policy's own preprocessor once over the whole dataset; keep columns it does not know."""
    processed = preprocessor(dict(tensors))
    out = {k: v for k, v in processed.items() if isinstance(v, torch.Tensor)}
    if EXECUTED_ACTION in tensors:  # not a LeRobot batch key: the preprocessor drops it
        out[EXECUTED_ACTION] = tensors[EXECUTED_ACTION]
    return out


def check_episodes(cfg: TrainPipelineConfig, root: Path) -> None:
    """--dataset.episodes must name episodes the dataset has (LeRobot's own error names none of them)."""
    import json

    if cfg.dataset.episodes is None:
        return
    total = json.loads((root / "meta" / "info.json").read_text())["total_episodes"]
    absent = [e for e in cfg.dataset.episodes if not 0 <= e < total]
    if absent or not cfg.dataset.episodes:
        raise TrainingError(f"--dataset.episodes: {root} has episodes 0..{total - 1}, not {absent or '[]'}; pick"
                            " from those")


def check_training_flags(cfg: TrainPipelineConfig) -> None:
    """Sizes that cannot train fail before any work, with the flag named."""
    for flag, value in (("--steps", cfg.steps), ("--batch_size", cfg.batch_size), ("--save_freq", cfg.save_freq)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise TrainingError(f"{flag} must be a whole number >= 1, got {value!r}")


def check_output_dir_writable(out: Path) -> None:
    """Create --output_dir and write a probe with the longest name a checkpoint save uses, before any work."""
    probe = out / "checkpoints" / ".000000.partial"
    try:
        with signals_held():  # a Ctrl-C or SIGTERM mid-probe would leave its file, and so the folder, behind
            probe.mkdir(parents=True, exist_ok=True)
            (probe / "probe").write_text("")
            (probe / "probe").unlink()
            probe.rmdir()
    except OSError as e:
        raise TrainingError(f"--output_dir={out} is not writable ({e.strerror}); choose another --output_dir") from None


CHECKPOINT_EXTRA_BYTES = 64_000  # configs, processors with their stats, RNG states: about 40 kB measured


def checkpoint_steps(cfg: TrainPipelineConfig, start: int, validated: bool) -> int:
    """How many checkpoints a run from step `start` writes: every --save_freq, the last step and each validated one."""
    import math

    if cfg.steps <= start:
        return 0

    def multiples(k: int) -> int:  # of k in (start, steps]
        return cfg.steps // k - start // k

    n = multiples(cfg.save_freq)
    if validated:
        n += multiples(cfg.eval_freq) - multiples(math.lcm(cfg.save_freq, cfg.eval_freq))
    on_grid = cfg.steps % cfg.save_freq == 0 or (validated and cfg.steps % cfg.eval_freq == 0)
    return n + (not on_grid)


def check_checkpoint_space(cfg: TrainPipelineConfig, policy, optimizer, start: int, validated: bool) -> None:
    """Refuse, before the first step, a run whose checkpoints cannot fit on --output_dir's disk: each holds the
    weights and the optimizer's state (Adam's two moments a weight it trains)."""
    from vins_lerobot.disk import NoSpace, check_space

    weights = 4 * sum(p.numel() for p in policy.parameters())
    optimized = 4 * sum(p.numel() for group in optimizer.param_groups for p in group["params"])
    moments = 2 if "adam" in type(optimizer).__name__.lower() else 0
    n = checkpoint_steps(cfg, start, validated)
    try:
        check_space(Path(cfg.output_dir), n * (weights + moments * optimized + CHECKPOINT_EXTRA_BYTES),
                    f"{n} checkpoint{'s' * (n != 1)} of a {cfg.policy.type} policy", "--output_dir")
    except NoSpace as e:
        raise TrainingError(str(e)) from None


def check_learning_curve_flags(cfg: TrainPipelineConfig) -> None:
    """--eval_freq N evaluates every N steps on the validation seeds (0: never); bad values fail before any work."""
    if cfg.eval_freq < 0:
        raise TrainingError(f"--eval_freq must be >= 0 steps (0: no learning curve), got {cfg.eval_freq}")
    if cfg.eval_freq > 0 and cfg.eval.n_episodes < 1:
        raise TrainingError(f"--eval.n_episodes must be >= 1 to evaluate every {cfg.eval_freq} steps,"
                            f" got {cfg.eval.n_episodes}")


def _value_mean_out_of_bounds(policy_cfg, logs: dict, slack: float = 1.0) -> bool:
    v = logs.get("value_mean")
    return (v is not None and getattr(policy_cfg, "horizon", None) is not None
            and not policy_cfg.v_min - slack <= v <= policy_cfg.v_max + slack)


def save_checkpoint_atomically(checkpoint_dir: Path, step: int, cfg, policy, optimizer, scheduler, preprocessor,
                               postprocessor, demonstrations: dict | None = None) -> None:
    """LeRobot's save_checkpoint into a hidden sibling, renamed into place when every file is written: a kill
    mid-save leaves no half checkpoint (the hidden one is replaced by the next save)."""
    from vins_lerobot.atomic import writing_folder

    with writing_folder(checkpoint_dir) as partial:
        save_checkpoint(partial, step, cfg, policy, optimizer, scheduler, preprocessor, postprocessor)
        noise = getattr(policy, "_noise", None)  # vins's own random stream (search=auto): resumed as LeRobot's are
        if noise is not None:
            from safetensors.torch import save_file

            save_file({"state": noise.get_state()}, str(partial / "training_state" / NOISE_RNG_STATE))
        if demonstrations is not None:  # beside the weights: evaluation leaves these seeds out, dataset or none
            import json

            from vins_lerobot.checkpoints import DEMONSTRATION_SEEDS

            (partial / PRETRAINED_MODEL_DIR / DEMONSTRATION_SEEDS).write_text(json.dumps(demonstrations))


def demonstration_record(root: Path) -> dict | None:
    """The env and the reset seeds of a dataset make_demos wrote (None for a dataset of unknown origin)."""
    from vins_lerobot.data.check import dataset_env_id
    from vins_lerobot.data.demos import dataset_seeds

    env_id = dataset_env_id(root)
    return None if env_id is None else {"env_id": env_id, "seeds": sorted(dataset_seeds(root))}


def check_env_matches_dataset(env, env_id: str) -> None:
    """An --env.type/--env.task naming another task than the dataset's is refused: the checkpoint records one env."""
    from vins_lerobot.envs.lerobot_config import env_id_of

    named = env_id_of({"type": env.type, "task": getattr(env, "task", None)})
    if named != env_id:
        raise TrainingError(f"--env names {named or env.type}, but the dataset's demonstrations are {env_id}: drop"
                            " --env (the dataset's env is recorded), or train on a dataset of that task")


def update_last_link(checkpoint_dir: Path) -> None:
    """Point checkpoints/last at `checkpoint_dir` in one rename (LeRobot's own update unlinks, then links: a kill
    between the two leaves no `last`)."""
    from vins_lerobot.atomic import point_symlink

    point_symlink(checkpoint_dir.parent / "last", checkpoint_dir.name)


def update_best_checkpoint(checkpoint_dir: Path) -> None:
    """Point checkpoints/best at `checkpoint_dir`, replacing the link in one rename."""
    from vins_lerobot.atomic import point_symlink

    point_symlink(checkpoint_dir.parent / BEST_CHECKPOINT_LINK, checkpoint_dir.name)


def best_curve_step(rows: list[dict]) -> int | None:
    """The stopping rule: the evaluated step with the highest validation success (the earliest on a tie)."""
    if not rows:
        return None
    return int(max(rows, key=lambda r: (r["success_rate"], -r["step"]))["step"])


def report_value_range(policy) -> None:
    """V's range on the training states against [v_min, v_max], logged at the end; a warning when outside."""
    from vins_lerobot.policies.vins.value_report import value_report

    demos = policy.demos
    report = value_report(policy, demos.state, demos.goal, demos.mc_return)
    logging.info("%s", report.line("the training states"))
    warning = report.out_of_bounds()
    if warning:
        logging.warning("%s", warning)


def train(cfg: TrainPipelineConfig, progress: bool = True, stop_at_ceiling: bool = False,
          validation: Callable | None = None) -> TrainResult:
    """`train_in_memory`, and a run that fails or is interrupted before it writes any file leaves no output folder
    behind (one would block both --resume and a fresh run)."""
    if cfg.output_dir is None:
        return train_in_memory(cfg, progress, stop_at_ceiling, validation)
    with exclusive(Path(cfg.output_dir), "--output_dir"):  # one run a folder (a second is refused, naming the first)
        if (not cfg.resume and not name_too_long(Path(cfg.output_dir))  # what a run interrupted before its
                and (Path(cfg.output_dir) / "checkpoints").is_dir()):
            remove_if_empty(Path(cfg.output_dir))  # first write leaves (folders, no file): cleared, nothing lost
        existed = os.path.lexists(cfg.output_dir)  # lexists: no error on a bad name
        try:
            return train_in_memory(cfg, progress, stop_at_ceiling, validation)
        except BaseException:
            if not existed:
                remove_if_empty(Path(cfg.output_dir))
            raise


def train_in_memory(cfg: TrainPipelineConfig, progress: bool = True, stop_at_ceiling: bool = False,
                    validation: Callable | None = None) -> TrainResult:
    """Train `cfg.policy` on `cfg.dataset` into `cfg.output_dir` (LeRobot's checkpoint layout).

    With `cfg.eval_freq` > 0 and a `validation` (a class like `eval/learning_curve.py: LearningCurve`, built as
    `validation(output_dir, dataset_root, policy_cfg, preprocessor, n_episodes)`; the caller passes one when the
    dataset's env is known), the policy is also evaluated every `eval_freq` steps on `cfg.eval.n_episodes`
    validation episodes, into `learning_curve.csv` / `.png`. With `stop_at_ceiling`,
    training ends at the first validation success of 100%: the stopping rule keeps the earliest best step, so
    no later step could be chosen and checkpoints/best is the one the full run would keep.
    """
    from tqdm import tqdm

    if cfg.output_dir is not None and (reason := name_too_long(Path(cfg.output_dir))):  # LeRobot's validate stats it
        raise TrainingError(f"--output_dir={cfg.output_dir} cannot be written ({reason}); choose another --output_dir")
    checkpoints = None if cfg.output_dir is None else Path(cfg.output_dir) / "checkpoints"
    if (not cfg.resume and checkpoints is not None and checkpoints.is_dir()
            and any(not p.name.startswith(".") for p in checkpoints.iterdir())):  # a hidden one is a save cut short
        raise TrainingError(f"--output_dir={cfg.output_dir} holds an earlier run's checkpoints; pass --resume=true to"
                            " continue it, or choose another --output_dir")
    cfg.validate()
    torch.set_num_threads(1)  # small MLPs: more threads contend and run 10-30x slower here
    root = check_dataset_root(cfg)
    check_episodes(cfg, root)
    check_training_flags(cfg)
    check_learning_curve_flags(cfg)
    check_output_dir_writable(Path(cfg.output_dir))
    demonstrations = demonstration_record(root)  # read once: every checkpoint keeps a copy
    if demonstrations is not None:
        if cfg.env is None:  # train_config.json's env: where the checkpoint names its env
            from vins_lerobot.envs.lerobot_config import env_config
            from vins_lerobot.envs.tasks import get_task

            cfg.env = env_config(get_task(demonstrations["env_id"]))
        else:
            check_env_matches_dataset(cfg.env, demonstrations["env_id"])
        if cfg.env is not None:  # named once: the seeds' record keeps only the seeds
            demonstrations = {"seeds": demonstrations["seeds"]}
    if cfg.seed is not None:
        set_seed(cfg.seed)
    dataset = LeRobotDataset(cfg.dataset.repo_id, root=root, episodes=cfg.dataset.episodes)
    if cfg.eval_freq > 0 and validation is not None and getattr(cfg.policy, "search_holdout", 0) is None:
        cfg.policy.search_holdout = 0.0  # vins: the validation episodes choose the search, so V and M see every episode
    policy = make_policy(cfg.policy, ds_meta=dataset.meta)
    if cfg.policy.pretrained_path:  # resuming or fine-tuning: keep the checkpoint's normalisation
        preprocessor, postprocessor = make_pre_post_processors(cfg.policy, pretrained_path=cfg.policy.pretrained_path)
    else:
        preprocessor, postprocessor = make_pre_post_processors(cfg.policy, dataset_stats=dataset.meta.stats)
    optimizer, scheduler = make_optimizer_and_scheduler(cfg, policy)
    step = 0
    if cfg.resume:
        step, optimizer, scheduler = load_training_state(cfg.checkpoint_path, optimizer, scheduler)
        noise_state = Path(cfg.checkpoint_path) / "training_state" / NOISE_RNG_STATE
        if getattr(policy, "_noise", None) is not None and noise_state.is_file():
            from safetensors.torch import load_file

            policy._noise.set_state(load_file(str(noise_state))["state"])
    if cfg.output_dir is not None and cfg.save_checkpoint:
        check_checkpoint_space(cfg, policy, optimizer, step, validated=cfg.eval_freq > 0 and validation is not None)

    device = torch.device(cfg.policy.device or "cpu")
    raw = load_training_tensors(dataset, cfg.policy)
    check_finite(raw)
    data = {k: v.to(device) for k, v in normalised_tensors(raw, preprocessor).items()}
    n_frames = len(next(iter(data.values())))
    logging.info("training %s on %d frames of %s, in memory; output %s", cfg.policy.type, n_frames, root, cfg.output_dir)
    curve = None
    if cfg.eval_freq > 0 and validation is None:
        logging.info("no validation env is known for %s (its metadata names none): training to --steps=%d without"
                     " validation; checkpoints/last is the result", root, cfg.steps)
    elif cfg.eval_freq > 0:
        curve = validation(cfg.output_dir, root, cfg.policy, preprocessor, cfg.eval.n_episodes)
        curve.resume(step)
    warned_bounds = False

    policy.train()
    bar = tqdm(total=cfg.steps, initial=step, desc=f"train {cfg.policy.type}", unit="step", disable=not progress,
               dynamic_ncols=True)
    last_saved = None  # the newest checkpoint
    last_good = None  # the newest checkpoint whose weights gave a finite loss on the next minibatch
    logs: dict = {}
    start = time.perf_counter()
    try:
        while step < cfg.steps:
            idx = torch.randint(n_frames, (cfg.batch_size,), device=device)
            batch = {k: v[idx] for k, v in data.items()}
            loss, logs = policy.forward(batch)
            logs = logs or {}  # stock policies (Diffusion) return None
            if not math.isfinite(loss.item()):
                if last_saved is not None and last_saved != last_good:  # never resumed from, nor re-linked as last
                    write_text(last_saved / NON_FINITE_MARK, f"the loss after these weights is non-finite: {logs}\n")
                if last_good is not None and last_good != last_saved:  # --resume continues from good weights
                    update_last_link(last_good)
                elif last_good is None and last_saved is not None:  # every checkpoint of this run is bad
                    (last_saved.parent / "last").unlink(missing_ok=True)
                where = f"; the last good checkpoint is {last_good}" if last_good else "; no good checkpoint was written"
                raise TrainingError(f"non-finite loss at step {step + 1} ({logs}){where}. Lower the learning rates.")
            last_good = last_saved
            loss.backward()
            if cfg.optimizer.grad_clip_norm > 0:
                torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.optimizer.grad_clip_norm)
            optimizer.step()
            optimizer.zero_grad(set_to_none=True)
            if scheduler is not None:
                scheduler.step()
            if hasattr(policy, "update"):
                policy.update()
            step += 1
            bar.update(1)
            if cfg.log_freq > 0 and step % cfg.log_freq == 0:
                bar.set_postfix({k: f"{v:.3g}" for k, v in {"loss": loss.item(), **logs}.items()}, refresh=False)
                if not warned_bounds and _value_mean_out_of_bounds(cfg.policy, logs):
                    warned_bounds = True
                    logging.warning("step %d: V's mean on the batch is %.1f, outside [%g, %g], the range every return"
                                    " lies in: the value function is diverging (clip_targets=%s)", step,
                                    logs["value_mean"], cfg.policy.v_min, cfg.policy.v_max, cfg.policy.clip_targets)
            evaluated = curve is not None and step % cfg.eval_freq == 0
            if evaluated:
                row = curve.record(step, policy, preprocessor, postprocessor, logs)
                logging.info("step %d: validation success %.1f%% (at the end %.1f%%)%s", step, 100 * row["success_rate"],
                             100 * row["final_success_rate"],
                             f", V - return {row['value_bias']:+.2f}" if "value_bias" in row else "")
            # Every evaluated step is also a checkpoint, so the best one can be kept.
            if cfg.save_checkpoint and (step % cfg.save_freq == 0 or step == cfg.steps or evaluated):
                checkpoint_dir = get_step_checkpoint_dir(cfg.output_dir, cfg.steps, step)
                save_checkpoint_atomically(checkpoint_dir, step, cfg, policy, optimizer, scheduler, preprocessor,
                                           postprocessor, demonstrations)
                update_last_link(checkpoint_dir)
                last_saved = checkpoint_dir
                if evaluated and best_curve_step(curve.rows) == step:
                    update_best_checkpoint(checkpoint_dir)
            if evaluated and stop_at_ceiling and row["success_rate"] >= 1.0:
                logging.info("step %d: validation success is 100%%, no later step can be kept: stopping", step)
                break
    finally:
        bar.close()
        if curve is not None:
            curve.close()
    elapsed = time.perf_counter() - start - (curve.seconds if curve is not None else 0.0)  # updates only
    logging.info("done: %d steps in %.1f s; last losses %s", step, elapsed, logs)
    policy.eval()
    if hasattr(policy, "value") and getattr(policy, "demos", None) is not None:
        report_value_range(policy)
    best_step = best_curve_step(curve.rows) if curve is not None else None
    if best_step is not None:
        row = next(r for r in curve.rows if r["step"] == best_step)
        logging.info("best validation checkpoint: step %d (success %.1f%%), checkpoints/%s", best_step,
                     100 * row["success_rate"], BEST_CHECKPOINT_LINK)
    return TrainResult(Path(cfg.output_dir), policy, preprocessor, postprocessor, step, elapsed, logs, best_step)
