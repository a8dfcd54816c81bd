"""Behavioural cloning, the baseline: `--policy.type=bc`."""

from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from vins_lerobot.policies.common import StatePolicyConfig


@PreTrainedConfig.register_subclass("bc")
@dataclass
class BcConfig(StatePolicyConfig):
    """An MLP from the normalised (state, goal) to the action, trained with MSE on the expert's actions.

    Every field is documented on `StatePolicyConfig`; BC adds none.
    """
