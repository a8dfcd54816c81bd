"""IQL through torchrl: its IQLLoss on the dataset's transitions, its actor's mean as the action."""

from __future__ import annotations

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from vins_lerobot.policies.common import StatePolicy, dataset_transitions, one_torch_thread
from vins_lerobot.policies.iql.configuration_iql import IqlConfig
from vins_lerobot.policies.transitions import INDEX


class IqlPolicy(StatePolicy):
    config_class = IqlConfig
    name = "iql"

    def __init__(self, config: IqlConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictSequential
        from torchrl.modules import MLP, IndependentNormal, ProbabilisticActor, ValueOperator
        from torchrl.objectives import IQLLoss, SoftUpdate

        super().__init__(config, dataset_meta, dataset_stats)
        # Built for training: (s', r, done, the executed action) of every frame, looked up by its index.
        self.demos = None if dataset_meta is None else dataset_transitions(config, dataset_meta, dataset_stats,
                                                                           config.gamma)
        c = config
        obs_dim, cells = c.state_dim + c.goal_dim, [c.hidden_dim] * c.n_hidden_layers
        # The IQL paper's policy for its locomotion tasks: a Gaussian whose mean is squashed by tanh, the action
        # itself not (a tanh-normal's density is infinite on the box's edge, where many expert actions sit, and
        # its fit then shrinks every action toward 0).
        def relu_mlp(in_features: int, out_features: int) -> nn.Module:
            return MLP(in_features=in_features, out_features=out_features, num_cells=cells, activation_class=nn.ReLU)

        params = TensorDictModule(nn.Sequential(relu_mlp(obs_dim, 2 * c.action_dim),
                                                NormalParamExtractor(scale_lb=c.min_action_std)),
                                  in_keys=["observation"], out_keys=["loc", "scale"])
        squash = TensorDictModule(torch.tanh, in_keys=["loc"], out_keys=["loc"])
        actor = ProbabilisticActor(TensorDictSequential(params, squash), in_keys=["loc", "scale"],
                                   distribution_class=IndependentNormal)
        qvalue = ValueOperator(relu_mlp(obs_dim + c.action_dim, 1), in_keys=["observation", "action"])
        value = ValueOperator(relu_mlp(obs_dim, 1), in_keys=["observation"])
        self.iql = IQLLoss(actor, qvalue, value, expectile=c.expectile, temperature=c.temperature)
        self.iql.make_value_estimator(gamma=c.gamma)
        self._target_updater = SoftUpdate(self.iql, tau=c.target_tau)

    def get_optim_params(self):
        return [p for p in self.iql.parameters() if p.requires_grad]

    def reset(self) -> None:
        pass

    def update(self) -> None:
        """After each optimizer step (our trainer and lerobot-train call it): Polyak-average the target Qs."""
        self._target_updater.step()

    def _observation(self, batch: dict[str, Tensor]) -> Tensor:
        return torch.cat([self.state(batch), self.goal(batch)], dim=-1)

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        from tensordict import TensorDict

        demos = self.demos
        if demos is None or INDEX not in batch:
            raise ValueError("the iql policy trains on its dataset's transitions, by each frame's 'index': build it with"
                             " the dataset's metadata (make_policy(cfg, ds_meta=dataset.meta)), as lerobot-train and"
                             " pipelines/train.py do")
        rows = demos.rows(batch[INDEX])
        demos.check_normalised(self.state(batch), rows)
        nxt = demos.next_row[rows]
        next_observation = torch.cat([demos.state[nxt], demos.goal[nxt]], dim=-1)
        terminal = (demos.done[rows] | ~demos.real_next[rows])[:, None]
        # What the env executed drives s', where the dataset records it; otherwise the label.
        action = demos.executed_action[rows] if demos.executed_action is not None else batch[ACTION]
        transitions = TensorDict({
            "observation": self._observation(batch), "action": action,
            "next": {"observation": next_observation, "reward": demos.reward[rows][:, None],
                     "done": terminal, "terminated": terminal},
        }, batch_size=[len(action)])
        losses = self.iql(transitions)
        loss = losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_value"]
        return loss, {k: v.detach().item() for k, v in losses.items() if k.startswith("loss_")}

    @one_torch_thread
    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        observation = self._observation(batch)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.iql.actor_network(TensorDict({"observation": observation},
                                                     batch_size=[len(observation)]))["action"]

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch)[:, None]
