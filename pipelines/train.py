"""Train a policy with lerobot-train's flags, on the dataset held in memory.

    python pipelines/train.py --policy.type=vins --dataset.root=datasets/fetch_push_200 --output_dir=outputs/vins_push

Same flags as `lerobot-train` (LeRobot's TrainPipelineConfig and parser); the defaults that differ are
set for small state-only datasets on a CPU: --batch_size=256 --steps=20000 --save_freq=5000
--log_freq=200 --num_workers=0 --eval_freq=5000 --eval.n_episodes=100 --wandb.enable=false.
--dataset.repo_id defaults to local/<root folder name>. `--resume=true --output_dir=X` picks up
X/checkpoints/last.

The stopping rule, the same for every policy: train 20,000 steps, evaluate every --eval_freq steps on
--eval.n_episodes episodes of the validation seed stream (never the evaluation one), and keep the checkpoint
with the highest success as X/checkpoints/best (ties: the earliest). The evaluations are the learning curve,
X/learning_curve.csv and .png (for vins also V against the Monte-Carlo return on 20 held-out expert
episodes); training itself is unchanged by them. --eval_freq=0 turns both off.
"""


import contextlib
import logging
import os
import sys
from pathlib import Path

from vins_lerobot.cli import failed, help_text_only_for_help, innermost_message

DEFAULTS = {
    "batch_size": "256",
    "steps": "20000",
    "save_freq": "5000",
    "log_freq": "200",
    "num_workers": "0",
    "eval_freq": "5000",  # the stopping rule: validation every 5,000 steps, checkpoints/best the highest
    "eval.n_episodes": "100",
    "wandb.enable": "false",
}


def _value(argv: list, name: str):
    for i, arg in enumerate(argv):
        if arg.startswith(f"--{name}="):
            return arg.split("=", 1)[1]
        if arg == f"--{name}" and i + 1 < len(argv):
            return argv[i + 1]
    return None


def undashed(argv: list[str]) -> list[str]:
    """--output-dir=X and --eval-freq 5 as LeRobot spells them (--output_dir, --eval_freq): one flag, two spellings."""
    out = []
    for arg in argv:
        if arg.startswith("--") and len(arg) > 2:
            name, sep, value = arg[2:].partition("=")
            arg = f"--{name.replace('-', '_')}{sep}{value}"
        out.append(arg)
    return out


def with_defaults(argv: list[str]) -> list[str]:
    """Our CPU defaults, then the user's flags (which win); repo_id and resume's config_path derived."""
    argv = undashed(argv)
    resume = (_value(argv, "resume") or "").lower() in ("true", "1")
    if resume:  # the checkpoint's train_config.json holds the run's settings; flags given still win
        extra = []
    else:
        extra = [f"--{k}={v}" for k, v in DEFAULTS.items() if _value(argv, k) is None]
    if not resume and _value(argv, "eval.batch_size") is None:  # our evaluator steps 10 envs at a time anyway
        n = _value(argv, "eval.n_episodes")
        extra.append(f"--eval.batch_size={min(10, int(n)) if n and n.lstrip('-').isdigit() else 10}")
    root = _value(argv, "dataset.root")
    if root and _value(argv, "dataset.repo_id") is None:
        extra.append(f"--dataset.repo_id=local/{Path(root).name}")
    out = _value(argv, "output_dir")
    if resume and not out and _value(argv, "config_path") is None:
        from vins_lerobot.checkpoints import CheckpointError

        raise CheckpointError("--resume=true continues the run in --output_dir: pass --output_dir=<the run's folder>")
    if resume and out and _value(argv, "config_path") is None:
        from vins_lerobot.checkpoints import check_resumable

        last = Path(out) / "checkpoints" / "last"
        relink_last(last)
        check_resumable(last)  # a CheckpointError naming what is missing or damaged
        check_same_dataset(last / "pretrained_model" / "train_config.json", root)
        check_same_policy_type(last / "pretrained_model" / "train_config.json", _value(argv, "policy.type"))
        extra.append(f"--config_path={last / 'pretrained_model' / 'train_config.json'}")
    return extra + argv


def check_same_policy_type(train_config: Path, policy_type: str | None) -> None:
    """A resume keeps the run's policy type: another --policy.type is refused, naming both."""
    import json

    from vins_lerobot.checkpoints import CheckpointError

    recorded = (json.loads(train_config.read_text()).get("policy") or {}).get("type")
    if policy_type and recorded and policy_type != recorded:
        raise CheckpointError(f"--policy.type={policy_type}: the run being resumed trains {recorded}, and a resume"
                              " keeps its policy type; drop --policy.type, or train into a new --output_dir")


def check_same_dataset(train_config: Path, root: str | None) -> None:
    """A resume goes on with the run's own dataset: another --dataset.root (not a copy of it) is refused, naming
    both, since the checkpoint's normaliser and record of its demonstrations belong to the first."""
    import json

    from vins_lerobot.checkpoints import CheckpointError
    from vins_lerobot.data.check import dataset_fingerprint

    if not root:
        return
    recorded = (json.loads(train_config.read_text()).get("dataset") or {}).get("root")
    if not recorded or Path(recorded).resolve() == Path(root).resolve():
        return
    ours = dataset_fingerprint(Path(recorded))
    if ours is None:  # the run's dataset has moved: what the checkpoint recorded of its demonstrations must match
        from vins_lerobot.checkpoints import recorded_seeds
        from vins_lerobot.training.in_memory import demonstration_record

        recorded, theirs = recorded_seeds(train_config.parent), demonstration_record(Path(root))
        same = recorded is None or recorded == set((theirs or {}).get("seeds", []))
    else:
        same = ours == dataset_fingerprint(Path(root))
    if not same:
        raise CheckpointError(f"--resume=true continues a run trained on {recorded}; --dataset.root={root} is another"
                              " dataset (its features or meta/stats.json differ): drop --dataset.root, or train on it"
                              " into a new --output_dir")


def relink_last(last: Path) -> None:
    """A run killed inside LeRobot's update of checkpoints/last (unlink, then link) leaves no `last`: point it
    at the newest complete checkpoint, and say so."""
    from vins_lerobot.atomic import point_symlink
    from vins_lerobot.checkpoints import newest_resumable

    if last.exists() or not last.parent.is_dir() or (newest := newest_resumable(last.parent)) is None:
        return
    point_symlink(last, newest.name)
    print(f"{last} was missing or broken (a save was cut short); resuming from {newest.name}, the newest complete"
          " checkpoint", file=sys.stderr)


def main() -> int:
    """One run an --output_dir at a time: the lock is taken before anything is read or written there."""
    from vins_lerobot.locks import Busy, exclusive

    out = _value(undashed(sys.argv[1:]), "output_dir")
    if out:
        from vins_lerobot.cli import on_interrupt, writes_to
        from vins_lerobot.disk import remove_if_empty

        writes_to(Path(out))
        if not os.path.lexists(out):  # a run interrupted before its first file leaves no folder, wherever it was
            on_interrupt(lambda: remove_if_empty(Path(out)))
    try:
        with exclusive(Path(out), "--output_dir") if out else contextlib.nullcontext():
            return _main()
    except Busy as e:
        return failed(str(e), 2)


def _main() -> int:
    # The heavy imports run under run_cli's signal handlers: a Ctrl-C during them ends in one line too.
    from lerobot.configs import parser
    from lerobot.configs.train import TrainPipelineConfig

    import vins_lerobot.envs.lerobot_config  # noqa: F401  (registers the fetch and meta_world env types a checkpoint names)
    import vins_lerobot.policies  # noqa: F401  (registers bc and vins before the parser runs)
    from vins_lerobot.checkpoints import CheckpointError
    from vins_lerobot.training.in_memory import TrainingError, train

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    try:
        sys.argv = [sys.argv[0], *with_defaults(sys.argv[1:])]
    except CheckpointError as e:
        return failed(str(e), 2)

    @parser.wrap()
    def run(cfg: TrainPipelineConfig):
        from vins_lerobot.eval.learning_curve import dataset_validation

        root = Path(cfg.dataset.root) if cfg.dataset.root else None
        # Validation for the stopping rule when the dataset names its env (a dataset make_demos wrote).
        validation = dataset_validation(root) if root is not None and (root / "meta/info.json").is_file() else None
        return train(cfg, validation=validation)

    try:
        with help_text_only_for_help(sys.argv[1:]):
            result = run()
    except (TrainingError, FileExistsError, ValueError) as e:
        return failed(str(e), 2 if not isinstance(e, TrainingError) or "non-finite" not in str(e) else 1)
    except Exception as e:  # draccus (LeRobot's CLI parser) wraps a bad flag's error in its own
        if not type(e).__module__.startswith("draccus"):
            raise
        return failed(innermost_message(e), 2)
    print(f"checkpoints: {result.output_dir.resolve() / 'checkpoints'}")
    if result.best_step is not None:
        print(f"best on validation (the stopping rule): {result.output_dir.resolve() / 'checkpoints' / 'best'}"
              f" (step {result.best_step})")
    return 0


def kept_checkpoints() -> str:
    """run_cli's line for an interrupted run: what its --output_dir holds now."""
    out = _value(undashed(sys.argv[1:]), "output_dir")
    checkpoints = Path(out) / "checkpoints" if out else None
    if checkpoints is None or not checkpoints.is_dir() or not any(not p.name.startswith(".") for p in checkpoints.iterdir()):
        return "no checkpoint was written"
    return "the checkpoints written so far are kept; --resume=true continues from checkpoints/last"


if __name__ == "__main__":
    from vins_lerobot.cli import run_cli

    sys.exit(run_cli(main, kept_checkpoints))
