"""Trained checkpoints (LeRobot's `pretrained_model` folders): checked complete and matching a task before any
work (LeRobot would look for a missing file on the Hugging Face Hub instead), then loaded with their processors."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

from vins_lerobot.cli import own_reason

POLICY_TYPES = ("bc", "vins")  # the policies this project trains, evaluates and replays
PEER_POLICY_TYPES = ("diffusion", "iql")  # the study's peers, which the evaluator also runs


class CheckpointError(ValueError):
    """A checkpoint that is incomplete, damaged or made for another task; the message names the file or the fix."""


def check_safetensors(path: Path, what: str) -> dict[str, list[int]]:
    """A safetensors file's tensor shapes, checked by the library's own reader (its header parses and covers the
    whole file): a truncated or damaged file is named here, not deep inside torch."""
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(path, framework="pt") as f:
            return {key: list(f.get_slice(key).get_shape()) for key in f.keys()}
    except (OSError, SafetensorError):
        raise CheckpointError(f"{path} is truncated or damaged ({what}); use another checkpoint or train again") from None


def check_weights_fit(path: Path) -> None:
    """The weights have the shapes the checkpoint's own config builds: another checkpoint's model.safetensors
    copied in (another task's state size) is named here, not in a size-mismatch traceback at load time."""
    from lerobot.policies.factory import get_policy_class

    shapes = check_safetensors(path / "model.safetensors", "the weights")
    config = policy_config(path)
    with contextlib.redirect_stdout(io.StringIO()):
        expected = {k: list(v.shape) for k, v in get_policy_class(config.type)(config).state_dict().items()}
    held = set(shapes)
    missing = sorted(set(expected) - held)
    if missing:
        raise CheckpointError(f"{path / 'model.safetensors'} holds the weights of {weights_owner(held)}, not of the"
                              f" {config.type} policy its config.json names ({len(missing)} of its parameters are"
                              f" absent, e.g. {missing[0]}); use the checkpoint they were saved with")
    for key, shape in shapes.items():
        if key in expected and shape != expected[key]:
            raise CheckpointError(f"{path / 'model.safetensors'} holds {key} of shape {shape} where its"
                                  f" config.json builds {expected[key]}: the weights belong to another checkpoint"
                                  " (another task?); use the checkpoint they were saved with")


def weights_owner(keys: set[str]) -> str:
    """Which policy type a state dict's keys belong to, from their top-level modules."""
    tops = {k.split(".", 1)[0] for k in keys}
    for name, modules in (("a vins policy", {"bc", "model", "value"}), ("a bc policy", {"actor"}),
                          ("an iql policy", {"iql"}), ("a diffusion policy", {"diffusion"})):
        if modules <= tops:
            return name
    return f"another policy (modules {sorted(tops)[:4]})"


def read_json(path: Path) -> dict:
    """A checkpoint's JSON file, or an error naming it (missing, or not JSON)."""
    if not Path(path).is_file():
        raise CheckpointError(f"{path} is missing; the checkpoint is incomplete")
    try:
        return json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CheckpointError(f"{path} is not valid JSON ({e}); the checkpoint is damaged") from None


NON_FINITE_MARK = "non_finite_loss.txt"  # beside pretrained_model: weights whose next loss was NaN or inf


def check_resumable(last: Path) -> None:
    """checkpoints/last is complete enough for --resume: its configs, weights, optimizer and RNG state are all
    there and readable (LeRobot would otherwise fail midway with a traceback), and its weights were good."""
    pretrained, state = last / "pretrained_model", last / "training_state"
    if (last / NON_FINITE_MARK).exists():
        raise CheckpointError(f"--resume: {last}'s weights gave a non-finite loss ({last / NON_FINITE_MARK}); resume"
                              " from an earlier checkpoint (--config_path) or train again with lower learning rates")
    if not (pretrained / "train_config.json").is_file():
        raise CheckpointError(f"--resume: no checkpoint at {pretrained / 'train_config.json'}; train into this"
                              " --output_dir first")
    if not state.is_dir():
        raise CheckpointError(f"--resume: {state} is missing (the optimizer and RNG state); resume from a complete"
                              " checkpoint or train again")
    for name in ("train_config.json", "config.json"):
        read_json(pretrained / name)
    check_safetensors(pretrained / "model.safetensors", "the weights")
    for name in ("training_step.json", "optimizer_param_groups.json"):
        read_json(state / name)
    for name in ("optimizer_state.safetensors", "rng_state.safetensors"):
        if not (state / name).is_file():
            raise CheckpointError(f"--resume: {state / name} is missing; resume from a complete checkpoint")
        check_safetensors(state / name, "the training state")


def newest_resumable(checkpoints: Path) -> Path | None:
    """The newest numbered checkpoint under `checkpoints` that --resume can use (a kill may have cut the newest
    save short, or LeRobot's non-atomic update of `last` may have left no link)."""
    steps = sorted((p for p in Path(checkpoints).glob("[0-9]*") if p.name.isdigit() and p.is_dir()), reverse=True)
    for step in steps:
        try:
            check_resumable(step)
        except CheckpointError:
            continue
        return step
    return None


def check_checkpoint(path: Path, types: tuple[str, ...] = POLICY_TYPES) -> dict:
    """The checkpoint's config.json, or a clear error naming what is missing (LeRobot would look for a missing
    file on the Hugging Face Hub instead)."""
    path = Path(path)
    if not (path / "config.json").is_file() or not (path / "model.safetensors").is_file():
        raise CheckpointError(f"--policy.path={path} is not a policy checkpoint (no config.json and model.safetensors);"
                              " pass a checkpoints/<step>/pretrained_model folder")
    config = read_json(path / "config.json")
    if config.get("type") not in types:
        raise CheckpointError(f"{path / 'config.json'} names a {config.get('type')!r} policy; this tool runs"
                              f" {', '.join(types)} checkpoints")
    if (path / "train_config.json").is_file():  # where the checkpoint's dataset is read from
        read_json(path / "train_config.json")
    for processor in ("policy_preprocessor.json", "policy_postprocessor.json"):
        if not (path / processor).is_file():
            raise CheckpointError(f"--policy.path={path} lacks {processor} (its normaliser); the checkpoint is incomplete")
        steps = read_json(path / processor).get("steps", [])
        for state in [s["state_file"] for s in steps if s.get("state_file")]:
            if not (path / state).is_file():
                raise CheckpointError(f"--policy.path={path} lacks {state} (its normaliser's statistics); the"
                                      " checkpoint is incomplete")
    try:
        check_weights_fit(path)
    except CheckpointError:
        raise
    except Exception as e:  # config.json's fields are not the policy's (draccus and the config's own checks)
        reason = own_reason(e) or (str(e).strip().splitlines()[-1] if str(e).strip() else e.__class__.__name__)
        raise CheckpointError(f"{path / 'config.json'} is not a valid {config.get('type')} config ({reason});"
                              " the checkpoint is damaged") from None
    return config


def check_policy_matches_task(config: dict, task, policy_path: Path | None = None) -> None:
    """A policy trained on another task (another state size or action, or, where `policy_path`'s training
    dataset is still there, another env) is refused before any rollout."""
    from lerobot.utils.constants import ACTION

    state_key = (config.get("state_keys") or [config.get("state_key") or "observation.state"])[0]
    state_shape = config.get("input_features", {}).get(state_key, {}).get("shape")
    if state_shape and state_shape[0] != task.state_dim:
        raise CheckpointError(f"the policy takes a {state_shape[0]}-dim state but {task.env_id} has {task.state_dim}:"
                              " it was trained on another task; pass the matching --env")
    if config.get("output_features", {}).get(ACTION, {}).get("shape", [task.action_dim])[0] != task.action_dim:
        raise CheckpointError(f"the policy's action is not {task.env_id}'s {task.action_dim}-dim action: it was trained"
                              " on another task; pass the matching --env")
    env_id, source = trained_env(Path(policy_path)) if policy_path is not None else (None, None)
    if env_id and env_id != task.env_id:  # Push and Pick share the state layout: the size cannot tell
        raise CheckpointError(f"the policy was trained on {env_id} ({source} says so), not {task.env_id}; pass the"
                              " matching --env" + (" or --dataset.root" if "dataset" in source else ""))


DEMONSTRATION_SEEDS = "demonstration_seeds.json"  # the training dataset's reset seeds, beside the weights


def recorded_seeds(policy_path: Path) -> set[int] | None:
    """The reset seeds of the checkpoint's training dataset as recorded at training time, or None."""
    path = Path(policy_path) / DEMONSTRATION_SEEDS
    return set(read_json(path)["seeds"]) if path.is_file() else None


def trained_env(policy_path: Path) -> tuple[str | None, str | None]:
    """The env id the checkpoint was trained on and what says so: its training dataset's provenance while that dataset
    is there, else the checkpoint's own record, train_config.json's `env` ((None, None): a dataset of unknown origin).
    Every tool reads a checkpoint's task through this."""
    from vins_lerobot.data.check import dataset_env_id

    policy_path = Path(policy_path)
    train_config = policy_path / "train_config.json"
    config = read_json(train_config) if train_config.is_file() else {}
    root = dataset_root_in(config)
    if root is not None and (root / "meta/info.json").is_file():
        return dataset_env_id(root), f"its dataset {root}"
    if env := config.get("env"):
        from vins_lerobot.envs.lerobot_config import env_id_of

        if (env_id := env_id_of(env)) is not None:
            return env_id, f"its {train_config.name}"
    seeds = policy_path / DEMONSTRATION_SEEDS  # where checkpoints written before train_config named the env kept it
    if seeds.is_file() and (env_id := read_json(seeds).get("env_id")):
        return env_id, f"its {DEMONSTRATION_SEEDS}"
    return None, None


def checkpoint_dataset_root(policy_path: Path) -> Path | None:
    """The dataset the checkpoint was trained on, as its train_config.json names it (None if it names none)."""
    train_config = Path(policy_path) / "train_config.json"
    return dataset_root_in(read_json(train_config)) if train_config.is_file() else None


def dataset_root_in(train_config: dict) -> Path | None:
    """The dataset root a train_config.json's contents name, if any."""
    root = (train_config.get("dataset") or {}).get("root")
    return Path(root) if root else None


def policy_config(path: str | Path, overrides: dict | None = None):
    """The checkpoint's policy config with eval-time `overrides`, checked by the config's own rules (a ValueError
    naming the option) without loading any weights."""
    import dataclasses

    import draccus
    from lerobot.configs.policies import PreTrainedConfig

    import vins_lerobot.policies  # noqa: F401
    from vins_lerobot.policies.common import upgraded_config

    # Decoded as PreTrainedConfig.from_pretrained decodes it, without its two draccus parses (each builds an argparse
    # help from every field's source: about 3 s a load); an older checkpoint's fields from today's spelling of them.
    config = draccus.decode(PreTrainedConfig, upgraded_config(read_json(Path(path) / "config.json")))
    for key in overrides or {}:
        if not any(f.name == key for f in dataclasses.fields(config)):
            raise ValueError(f"a {config.type} policy has no option '{key}'")
    if not overrides:
        return config
    return dataclasses.replace(config, **{k: typed_override(config, k, v) for k, v in overrides.items()})


def typed_override(config, key: str, value):
    """An eval-time option's value as its config field's type (bool, int, float, str, a list of them, or None where
    the field allows it); a value of another type is refused, naming the option and what it takes."""
    import types
    import typing

    hint = typing.get_type_hints(type(config))[key]
    options = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
        if type(None) in options:
            return None
    for option in (o for o in options if o is not type(None)):
        converted = _as_type(option, value)
        if converted is not _NOT:
            return converted
    wanted = " or ".join(getattr(o, "__name__", str(o)) for o in options).replace("NoneType", "none")
    raise ValueError(f"--policy.{key}={value!r}: {key} takes {wanted}")


_NOT = object()


def _as_type(kind, value):
    import typing

    if typing.get_origin(kind) is list:
        (item,) = typing.get_args(kind) or (object,)
        if not isinstance(value, list):
            return _NOT
        items = [value if item is object else _as_type(item, v) for v in value]
        return _NOT if any(i is _NOT for i in items) else items
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        return _NOT
    if kind is int:
        return value if isinstance(value, int) and not isinstance(value, bool) else _NOT
    if kind is float:
        return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else _NOT
    if kind is str:
        return value if isinstance(value, str) else _NOT
    return value


def load_policy(path: str | Path, overrides: dict | None = None):
    """A trained policy and its processors from a `pretrained_model` folder (safetensors only).

    `overrides` sets eval-time config fields (e.g. {"use_bc_prior": False, "alpha": 1.0}).
    """
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    config = policy_config(path, overrides)
    with contextlib.redirect_stdout(io.StringIO()):  # LeRobot prints "Loading weights from local directory"
        policy = get_policy_class(config.type).from_pretrained(path, config=config)
    preprocessor, postprocessor = make_pre_post_processors(config, pretrained_path=str(path))
    return policy, preprocessor, postprocessor
