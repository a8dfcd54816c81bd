"""Behavioural cloning: pi_BC(s, g) -> a, MSE on the demonstrations' actions."""

from __future__ import annotations

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from vins_lerobot.policies.bc.configuration_bc import BcConfig
from vins_lerobot.policies.common import StatePolicy, mlp, one_torch_thread


def bc_loss(pi_s: Tensor, a: Tensor) -> Tensor:
    """Behavioural cloning: L_bc = mean ||pi_BC(s) - a||^2 / m (MSE on the expert's actions)."""
    return torch.mean((pi_s - a) ** 2)


class BCActor(nn.Module):
    """pi_BC: MLP on the concatenated normalised state and goal, tanh into the normalised action box [-1, 1]."""

    def __init__(self, state_dim: int, goal_dim: int, action_dim: int, hidden_dim: int, n_hidden_layers: int):
        super().__init__()
        self.net = mlp(state_dim + goal_dim, action_dim, hidden_dim, n_hidden_layers)

    def forward(self, state: Tensor, goal: Tensor) -> Tensor:
        return torch.tanh(self.net(torch.cat([state, goal], dim=-1)))


class BcPolicy(StatePolicy):
    config_class = BcConfig
    name = "bc"

    def __init__(self, config: BcConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config, dataset_meta, dataset_stats)
        self.actor = BCActor(config.state_dim, config.goal_dim, config.action_dim, config.hidden_dim,
                             config.n_hidden_layers)

    def get_optim_params(self):
        return self.actor.parameters()

    def reset(self) -> None:
        pass

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        loss = bc_loss(self.actor(self.state(batch), self.goal(batch)), batch[ACTION])
        return loss, {"bc_loss": loss.item()}

    @one_torch_thread
    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.actor(self.state(batch), self.goal(batch))

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch)[:, None]
