"""What the bc and vins policies share: the config base, MLPs, feature checks and the processors."""

from __future__ import annotations

import copy
import functools
import logging
import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.optim.optimizers import AdamConfig
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.processor import (
    AddBatchDimensionProcessorStep,
    DeviceProcessorStep,
    NormalizerProcessorStep,
    ObservationProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    RenameObservationsProcessorStep,
    UnnormalizerProcessorStep,
)
from lerobot.processor.converters import (
    policy_action_to_transition,
    transition_to_policy_action,
)
from lerobot.utils.constants import (
    ACTION,
    POLICY_POSTPROCESSOR_DEFAULT_NAME,
    POLICY_PREPROCESSOR_DEFAULT_NAME,
)
from torch import Tensor, nn

from vins_lerobot.policies.transitions import DatasetTransitions

GOAL_NAMES = ("goal", "desired_goal")  # a feature observation.<one of these> is recognised as the goal
# Both keep the policy's action box [-1, 1] (BC's tanh, the search's clamp): min-max maps the data's range onto it.
ACTION_NORMALIZATIONS = ("MIN_MAX", "IDENTITY")


def feature_names(feature: dict | None, key: str, dim: int) -> list[str]:
    """A feature's dim names from a dataset's `names` (a list, or LeRobot's dict of lists), else `key[i]`."""
    names = (feature or {}).get("names")
    if isinstance(names, dict):
        names = [n for group in names.values() for n in (group if isinstance(group, list) else [group])]
    if isinstance(names, list) and len(names) == dim and all(isinstance(n, str) for n in names):
        return list(names)
    return [f"{key}[{i}]" for i in range(dim)]


@dataclass
class StatePolicyConfig(PreTrainedConfig):
    """MLP policies on the normalised state (and goal, if the task has one) of any LeRobot state dataset (not
    registered itself).

    Inputs are read from the dataset's features: `state_keys` (every `observation.*` state vector but the goal,
    concatenated) and `goal_key`; a task preset (`policies/presets.py`, chosen by the dataset's feature names) fills
    what is left unset. Each is normalised by the dataset's mean and std in the preprocessor (saved beside the
    weights); stds below `min_std` are raised to it, since some dims are constant in the demonstrations (Push's
    fingers) and would otherwise blow up off them. Actions are min-max normalised to [-1, 1] unless the preset
    says they already are.
    """

    n_obs_steps: int = 1
    # The task preset that fills the fields below left unset (policies/presets.py). None: the one whose feature names
    # the dataset has, or "none"; the checkpoint records which.
    preset: str | None = None
    # The state features, concatenated in this order. None: the preset's, else every observation.* state feature
    # of the dataset but the goal (resolved when the policy is built on the dataset).
    state_keys: list[str] | None = None
    # The goal feature. None: the preset's, else a feature named observation.goal or observation.desired_goal, else
    # none (the policies then read the state alone).
    goal_key: str | None = None
    state_names: list[str] | None = None  # names of the state dims, read from the dataset at creation
    action_names: list[str] | None = None  # names of the action dims, read from the dataset at creation
    # How actions are normalised: MIN_MAX (the data's range onto [-1, 1], the default) or IDENTITY (already in
    # [-1, 1]); None: the preset's.
    action_normalization: str | None = None
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )
    min_std: float = 1e-2  # floor of the normalisation std, in the feature's units
    hidden_dim: int = 256  # width of every MLP
    n_hidden_layers: int = 2  # depth of every MLP
    lr: float = 1e-3  # Adam learning rate of the BC policy (and the default of the others)
    push_to_hub: bool = False  # local checkpoints only; set with a repo_id to publish
    device: str | None = "cpu"  # small MLPs: the CPU is fast enough and deterministic
    # Torch threads of a process that trains the policy on the CPU, set when it is built for training (0: leave
    # torch's setting). These small MLPs ran 20x slower per update at torch's default with another process busy.
    cpu_threads: int = 1

    def __post_init__(self):
        super().__post_init__()
        for f in fields(self):  # NaN passes every range check below, and inf most of them
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"{f.name} must be a finite number, got {value}")
        if not isinstance(self.hidden_dim, int) or self.hidden_dim < 1:
            raise ValueError(f"hidden_dim must be a width >= 1, got {self.hidden_dim}")
        if not isinstance(self.n_hidden_layers, int) or self.n_hidden_layers < 0:
            raise ValueError(f"n_hidden_layers must be >= 0, got {self.n_hidden_layers}")
        from vins_lerobot.memory import check_fits, mlp_floats

        # Weights, their gradients and Adam's two moments, for each of the policy's networks.
        check_fits(f"{'an' if self.type[:1] in 'aeiou' else 'a'} {self.type} policy of hidden_dim={self.hidden_dim} and n_hidden_layers={self.n_hidden_layers}",
                   4 * self.n_networks * mlp_floats(self.hidden_dim, self.n_hidden_layers),
                   "lower hidden_dim or n_hidden_layers")
        if not isinstance(self.cpu_threads, int) or self.cpu_threads < 0:
            raise ValueError(f"cpu_threads must be a whole number >= 0 (0: torch's own setting), got {self.cpu_threads}")
        if not self.lr > 0 or not self.min_std > 0:
            raise ValueError(f"lr and min_std must be > 0, got lr={self.lr}, min_std={self.min_std}")
        if self.action_normalization is not None and self.action_normalization not in ACTION_NORMALIZATIONS:
            raise ValueError(f"action_normalization must be one of {ACTION_NORMALIZATIONS}, got"
                             f" {self.action_normalization!r}")
        from vins_lerobot.policies.presets import NO_PRESET, PRESETS

        if self.preset is not None and self.preset != NO_PRESET and self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {[*PRESETS, NO_PRESET]} (or unset: chosen by the dataset's"
                             f" feature names), got {self.preset!r}")

    n_networks = 1  # MLPs of hidden_dim x n_hidden_layers the policy holds (sizes its memory check)

    def apply_preset(self, preset: str | None) -> None:
        """Fill the fields left unset (None) from the task preset named `preset`, if there is one."""
        from vins_lerobot.policies.presets import preset_fields

        for name, value in preset_fields(preset).items():
            if hasattr(self, name) and getattr(self, name) is None:
                setattr(self, name, copy.deepcopy(value))

    def resolve_inputs(self, dataset_meta=None) -> None:
        """State keys, goal, names and the action normalisation, from the preset and the dataset, where unset."""
        features = getattr(dataset_meta, "features", {}) or {}
        for key in [k for k in self.input_features if (features.get(k) or {}).get("dtype") == "string"]:
            del self.input_features[key]  # text beside the state (a note, a language instruction) is no state vector
        if self.state_keys is None:
            from vins_lerobot.policies.presets import NO_PRESET, matching_preset

            if self.preset is None:
                self.preset = matching_preset(features) or NO_PRESET
            self.apply_preset(self.preset)
        vectors = self.vector_features
        if self.state_keys is None:
            if self.goal_key is None:
                self.goal_key = next((k for k in vectors if k.split(".", 1)[-1] in GOAL_NAMES), None)
            self.state_keys = [k for k in vectors if k != self.goal_key]
        if self.action_normalization is None:
            self.action_normalization = "MIN_MAX"
        self.normalization_mapping = {**self.normalization_mapping,
                                      "ACTION": NormalizationMode(self.action_normalization)}
        self.validate_features()
        for key in [*self.state_keys, *([self.goal_key] if self.goal_key else []), ACTION]:
            dtype = (features.get(key) or {}).get("dtype", "float32")
            if dtype in ("bool", "string"):  # the normalisers and the losses take numbers
                raise ValueError(f"the dataset's {key} is of dtype {dtype}; the {self.type} policy reads and regresses"
                                 " numbers: store it as float32 (a bool command as 0/1)")
        if self.state_names is None:
            self.state_names = [n for k in self.state_keys
                                for n in feature_names(features.get(k), k, self.input_features[k].shape[0])]
        if self.action_names is None:
            self.action_names = feature_names(features.get(ACTION), ACTION, self.action_dim)
        if len(self.state_names) != self.state_dim or len(self.action_names) != self.action_dim:
            raise ValueError(f"{len(self.state_names)} state names for a state of {self.state_dim} dims, or"
                             f" {len(self.action_names)} action names for {self.action_dim}: fix --policy.state_names"
                             " / --policy.action_names")

    @property
    def observation_delta_indices(self) -> list | None:
        return None

    @property
    def action_delta_indices(self) -> list | None:
        return None

    @property
    def reward_delta_indices(self) -> list | None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        # No global clipping: the value loss (in steps) would otherwise rescale the BC gradients too.
        return AdamConfig(lr=self.lr, grad_clip_norm=0.0)

    def get_scheduler_preset(self):
        return None

    @property
    def vector_features(self) -> list[str]:
        """The input features that are state vectors (LeRobot's STATE and ENV types), in the dataset's order."""
        return [k for k, f in self.input_features.items() if f.type in (FeatureType.STATE, FeatureType.ENV)]

    def validate_features(self) -> None:
        vectors = self.vector_features
        if self.state_keys is None:
            raise ValueError(f"the {self.type} policy's inputs are read from the dataset when the policy is built"
                             " (resolve_inputs); build it, or pass --policy.state_keys")
        if not self.state_keys:
            raise ValueError(f"the {self.type} policy reads a state (observation.* vectors) and the dataset has none"
                             f" (its inputs are {sorted(self.input_features) or 'none'}): these policies need a state"
                             " dataset; add observation.state or pass --policy.state_keys")
        for key in [*self.state_keys, *([self.goal_key] if self.goal_key else [])]:
            if key not in self.input_features:
                raise ValueError(f"the {self.type} policy reads the feature '{key}', which the dataset lacks (its state"
                                 f" features are {vectors}): pass --policy.state_keys / --policy.goal_key with those")
        if ACTION not in self.output_features:
            raise ValueError(f"the {self.type} policy needs an 'action' feature, which the dataset lacks")

    @property
    def state_dim(self) -> int:
        return sum(self.input_features[k].shape[0] for k in self.state_keys)

    @property
    def goal_dim(self) -> int:
        return self.input_features[self.goal_key].shape[0] if self.goal_key else 0

    @property
    def action_dim(self) -> int:
        return self.output_features[ACTION].shape[0]


def upgraded_config(config: dict) -> dict:
    """An older checkpoint's config.json in today's fields: `state_key` (its one state feature; every such checkpoint
    was Fetch's) becomes `state_keys` with the Fetch preset; `candidate_seed` and `value_layer_norm`, which only ever
    held their defaults, go (a value other than those is refused, naming it)."""
    from vins_lerobot.policies.presets import FETCH, preset_fields

    config = dict(config)
    for name, default in RETIRED_DEFAULTS.items():
        if (value := config.pop(name, default)) != default:
            raise ValueError(f"{name}={value!r} is no option any more (only {default!r} is built): this"
                             " checkpoint cannot be loaded as it was trained")
    state_key = config.pop("state_key", None)
    if state_key is not None and config.get("state_keys") is None:
        config["state_keys"], config["preset"] = [state_key], FETCH
        for name, value in preset_fields(FETCH).items():
            if name in config and config[name] is None:
                config[name] = copy.deepcopy(value)
    return config


# Fields older checkpoints hold at these values, that today's configs no longer have (`upgraded_config`).
RETIRED_DEFAULTS = {"candidate_seed": 0, "value_layer_norm": True}


def check_policy_config(policy_name: str, config: Any, expected: type) -> None:
    if not isinstance(config, expected):
        raise ValueError(
            f"a {policy_name} policy cannot be built from a '{getattr(config, 'type', type(config).__name__)}'"
            f" config: this checkpoint is of another policy type; load it with its own type"
        )


class StatePolicy(PreTrainedPolicy):
    """What every policy here does first: refuse a config of another type, resolve its inputs from the dataset
    (state features, goal, names, the preset) and check them. Subclasses build their networks after this."""

    config_class = StatePolicyConfig
    name = "state"  # not registered: only the subclasses' configs are

    def __init__(self, config: StatePolicyConfig, dataset_meta=None, dataset_stats=None):
        check_policy_config(self.name, config, self.config_class)
        super().__init__(config)
        config.resolve_inputs(dataset_meta)
        if dataset_meta is not None:  # built for training: the trainer's updates run on the process's threads
            if not config.pretrained_path:  # a fresh policy is normalised by the dataset's stats
                check_stats(config, dataset_stats, dataset_meta)
            set_cpu_threads(config)

    def state(self, batch: dict[str, Tensor]) -> Tensor:
        """The state of a batch: its state features (frame t), concatenated, (B, D)."""
        parts = [current(batch[k]) for k in self.config.state_keys]
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=-1)

    def goal(self, batch: dict[str, Tensor]) -> Tensor:
        """The goal of a batch, (B, G); (B, 0) for a task without one."""
        if self.config.goal_key:
            return current(batch[self.config.goal_key])
        s = current(batch[self.config.state_keys[0]])
        return s.new_zeros(s.shape[0], 0)


def check_stats(config: StatePolicyConfig, stats: dict | None, dataset_meta) -> None:
    """The dataset's stats for every feature the policy normalises, finite, before any training: without them
    LeRobot's normaliser passes values through unnormalised, and a NaN in them poisons every step."""
    root = getattr(dataset_meta, "root", "the dataset")
    where = f"{root}/meta/stats.json"
    normalised = [k for k, f in {**config.input_features, **config.output_features}.items()
                  if config.normalization_mapping.get(f.type.value, NormalizationMode.IDENTITY)
                  is not NormalizationMode.IDENTITY]
    for key in normalised:
        feature_stats = (stats or {}).get(key)
        if feature_stats is None:
            raise ValueError(f"{where} has no statistics for {key}, which the {config.type} policy normalises by:"
                             " recompute the dataset's stats (LeRobot's compute_stats) or rewrite the dataset")
        for name, value in feature_stats.items():
            if name in ("mean", "std", "min", "max") and not torch.isfinite(torch.as_tensor(value, dtype=torch.float64)).all():
                raise ValueError(f"{where} holds NaN or inf in {key}'s {name}: the data it was computed from has"
                                 " non-finite values; fix the data and recompute the stats")


def set_cpu_threads(config: StatePolicyConfig) -> None:
    """The process's torch threads to config.cpu_threads for a policy trained on the CPU, logged when it changes
    anything. Only a policy built for training sets it; acting guards itself (`one_torch_thread`)."""
    if (config.device or "cpu") != "cpu" or config.cpu_threads == 0 or torch.get_num_threads() == config.cpu_threads:
        return
    logging.getLogger(__name__).info(
        "%s policy on the CPU: torch now uses %d thread(s), not %d (small MLPs contend with more;"
        " --policy.cpu_threads=0 keeps torch's setting)", config.type, config.cpu_threads, torch.get_num_threads())
    torch.set_num_threads(config.cpu_threads)


def dataset_transitions(config: StatePolicyConfig, dataset_meta, dataset_stats=None, gamma: float = 1.0,
                        reward: str = "success") -> DatasetTransitions:
    """The training dataset's transitions by frame index, normalised as the trainer's preprocessor will: by the
    checkpoint's own processors when fine-tuning or resuming, by the dataset's stats otherwise."""
    if config.pretrained_path:
        normalize = PolicyProcessorPipeline.from_pretrained(
            config.pretrained_path, config_filename=f"{POLICY_PREPROCESSOR_DEFAULT_NAME}.json")
    else:
        normalize = make_state_goal_processors(config, dataset_stats)[0]
    return DatasetTransitions(dataset_meta.root, config.state_keys, config.goal_key, normalize, gamma, reward)


def mlp(in_dim: int, out_dim: int, hidden_dim: int, n_hidden_layers: int, layer_norm: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = in_dim
    for _ in range(n_hidden_layers):
        layers.append(nn.Linear(width, hidden_dim))
        if layer_norm:
            layers.append(nn.LayerNorm(hidden_dim))
        layers.append(nn.ReLU())
        width = hidden_dim
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


def one_torch_thread(fn):
    """Run `fn` on one torch thread and restore the caller's setting after: these small MLPs run 10x slower
    with more threads on a loaded machine, and a policy must not change its user's setting for good."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        threads = torch.get_num_threads()
        if threads == 1:
            return fn(*args, **kwargs)
        torch.set_num_threads(1)
        try:
            return fn(*args, **kwargs)
        finally:
            torch.set_num_threads(threads)

    return wrapper


def current(x: Tensor) -> Tensor:
    """The frame t of an observation that may come stacked with its next frame, (B, 2, D) -> (B, D)."""
    return x[:, 0] if x.dim() == 3 else x


def floor_std(stats: dict | None, min_std: float) -> dict | None:
    """The dataset stats with every std raised to at least `min_std`."""
    if stats is None:
        return None
    floored = {}
    for key, feature_stats in stats.items():
        feature_stats = dict(feature_stats)
        if "std" in feature_stats:
            std = torch.as_tensor(feature_stats["std"], dtype=torch.float32)
            feature_stats["std"] = torch.clamp(std, min=min_std)
        floored[key] = feature_stats
    return floored


class FeatureMismatch(ValueError):
    """An observation whose vectors are not the sizes the policy was trained on: another task's env or dataset."""


@dataclass
@ProcessorStepRegistry.register(name="vins_batch_observations")
class BatchObservationsStep(ObservationProcessorStep):
    """One unbatched observation gets a batch dim on every vector it holds: LeRobot's own step batches
    observation.state and observation.environment_state only, and a dataset frame has more (achieved_goal).
    An observation vector of another size than the policy's (`sizes`, saved with the checkpoint) is refused here,
    in one line, before the normaliser meets it as a tensor-size error."""

    sizes: dict[str, int] | None = None  # each state feature's size; None in checkpoints saved before the check

    def observation(self, observation):
        for key, size in (self.sizes or {}).items():
            v = observation.get(key)
            if isinstance(v, Tensor | np.ndarray) and v.ndim >= 1 and v.shape[-1] != size:
                raise FeatureMismatch(
                    f"the policy takes a {size}-dim {key} and this environment or dataset gives a {v.shape[-1]}-dim"
                    f" one: the policy was trained on another task (its features: {self.sizes}); evaluate it on its"
                    " own task's env (--env.type / --env.task) or dataset")
        if not any(isinstance(v, Tensor) and v.dim() == 1 for k, v in observation.items()
                   if k.startswith("observation.") and not k.startswith("observation.images")):
            return observation
        return {k: v.unsqueeze(0) if isinstance(v, Tensor) and v.dim() == 1 and k.startswith("observation.")
                and not k.startswith("observation.images") else v for k, v in observation.items()}

    def get_config(self) -> dict[str, Any]:
        return {"sizes": self.sizes}

    def transform_features(self, features):
        return features


def make_state_goal_processors(
    config: StatePolicyConfig, dataset_stats: dict[str, dict[str, Tensor]] | None = None
) -> tuple[PolicyProcessorPipeline[dict[str, Any], dict[str, Any]], PolicyProcessorPipeline[PolicyAction, PolicyAction]]:
    """LeRobot's standard pipeline: rename, batch dim, device, normalise; out: unnormalise, to CPU."""
    stats = floor_std(dataset_stats, config.min_std)
    features = {**config.input_features, **config.output_features}
    input_steps = [
        RenameObservationsProcessorStep(rename_map={}),
        BatchObservationsStep(sizes={k: int(f.shape[-1]) for k, f in config.input_features.items()
                                     if f.type in (FeatureType.STATE, FeatureType.ENV) and f.shape}),
        AddBatchDimensionProcessorStep(),
        DeviceProcessorStep(device=config.device),
        NormalizerProcessorStep(features=features, norm_map=config.normalization_mapping, stats=stats,
                                device=config.device),
    ]
    output_steps = [
        UnnormalizerProcessorStep(features=config.output_features, norm_map=config.normalization_mapping,
                                  stats=stats),
        DeviceProcessorStep(device="cpu"),
    ]
    return (
        PolicyProcessorPipeline[dict[str, Any], dict[str, Any]](steps=input_steps, name=POLICY_PREPROCESSOR_DEFAULT_NAME),
        PolicyProcessorPipeline[PolicyAction, PolicyAction](
            steps=output_steps,
            name=POLICY_POSTPROCESSOR_DEFAULT_NAME,
            to_transition=policy_action_to_transition,
            to_output=transition_to_policy_action,
        ),
    )


__all__ = ["FeatureMismatch", "FeatureType", "StatePolicyConfig", "check_policy_config", "current", "floor_std",
           "make_state_goal_processors", "mlp"]
