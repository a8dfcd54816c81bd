"""Implicit Q-learning (Kostrikov, Nair, Levine, ICLR 2022), the offline-RL peer: `--policy.type=iql`.

The losses and networks are torchrl's (`IQLLoss`, `ProbabilisticActor` with a Gaussian head, `ValueOperator`,
`SoftUpdate`), not written here; this config and its policy only feed them the dataset's transitions.
"""

from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig
from lerobot.optim.optimizers import AdamConfig

from vins_lerobot.policies.common import StatePolicyConfig


@PreTrainedConfig.register_subclass("iql")
@dataclass
class IqlConfig(StatePolicyConfig):
    """Q(s, g, a) (two, with Polyak-averaged targets), V(s, g) and a Gaussian actor whose mean is squashed by
    tanh, ReLU MLPs on the normalised state and goal, from the demonstrations' transitions (s, a executed, r, s'),
    with the reward VINS uses (-1 a step until the goal, 0 there) and an episode's last frame as terminal, as
    VINS's TD targets have it. The action is the actor's mean.

    Defaults are the IQL paper's for its locomotion tasks (expectile 0.7, temperature 3, lr 3e-4, tau 0.005,
    the tanh-mean Gaussian policy), with Fetch's usual discount (0.98 over 50-step episodes); the MLPs have the
    size of every policy here (2 x 256).
    """

    n_networks = 6  # the actor, two Q's and their targets, V
    expectile: float = 0.7  # tau of the expectile regression of V on Q
    temperature: float = 3.0  # beta of the advantage-weighted actor
    gamma: float = 0.98
    target_tau: float = 0.005  # Polyak rate of the target Q networks
    lr: float = 3e-4
    # Floor of the actor's std: without it, a dim the expert holds constant (Push's blocked gripper) collapses
    # its std and its 1/std^2 dominates the shared network's fit of the others.
    min_action_std: float = 0.1

    def __post_init__(self):
        super().__post_init__()
        if not 0 < self.expectile < 1:
            raise ValueError(f"expectile must be in (0, 1), got {self.expectile}")
        if not 0 <= self.gamma <= 1 or not 0 < self.target_tau <= 1 or not self.temperature > 0:
            raise ValueError(f"need gamma in [0, 1], target_tau in (0, 1] and temperature > 0, got {self.gamma},"
                             f" {self.target_tau}, {self.temperature}")
        if not self.min_action_std > 0:
            raise ValueError(f"min_action_std must be > 0, got {self.min_action_std}")

    # observation_delta_indices stays None: s' is looked up by the frame's index (policies/transitions.py).

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.lr, grad_clip_norm=0.0)
