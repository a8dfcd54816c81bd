"""The VINS options the investigation sweeps: the dynamics model's state subset, and training with every
non-default choice at once through the in-memory trainer, saved and reloaded."""

import math

import torch

from tests.policies.test_policies import act, checkpoint, env_observations
from vins_lerobot.eval.rollout import load_policy
from vins_lerobot.policies.vins.modeling_vins import DynamicsModel
from vins_lerobot.training.in_memory import train

VALUE_DIMS = ["grip_pos_x", "grip_pos_y", "grip_pos_z", "object_pos_x", "object_pos_y", "object_pos_z"]


def test_a_model_on_a_state_subset_carries_the_other_dims_over():
    torch.manual_seed(0)
    model = DynamicsModel(state_dim=6, action_dim=2, hidden_dim=16, n_hidden_layers=1, predicted_indices=[1, 4])
    s, a = torch.randn(5, 6), torch.randn(5, 2)
    out = model(s, a)
    delta = model.net(torch.cat([s, a], dim=-1))
    assert delta.shape == (5, 2)
    assert torch.equal(out[:, [0, 2, 3, 5]], s[:, [0, 2, 3, 5]])
    assert torch.allclose(out[:, [1, 4]], s[:, [1, 4]] + delta)


def test_every_option_trains_saves_and_reloads(push_demos, train_config, tmp_path):
    cfg = train_config("vins", push_demos.out, tmp_path / "run", steps=40, ns_anchor="mc_return",
                       interpolate_states=True, model_state_names=VALUE_DIMS, perturb_state_names=VALUE_DIMS)
    result = train(cfg, progress=False)
    assert all(math.isfinite(v) for v in result.last_logs.values()), result.last_logs
    assert result.policy.model.predicted_indices.tolist() == [0, 1, 2, 3, 4, 5]
    batch = env_observations()
    policy, pre, post = load_policy(checkpoint(result.output_dir))
    assert policy.config.ns_anchor == "mc_return" and policy.config.interpolate_states
    assert policy.config.model_state_names == VALUE_DIMS
    assert torch.equal(act(result.policy, result.preprocessor, result.postprocessor, batch), act(policy, pre, post, batch))
