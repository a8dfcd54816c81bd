"""The VINS options the investigation sweeps: the dynamics model's state subset, and training with every
non-default choice at once through the in-memory trainer, saved and reloaded."""

import math

import pytest
import torch

from tests.policies.test_policies import act, checkpoint, env_observations
from vins_lerobot.checkpoints import load_policy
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


@pytest.mark.slow
def test_the_search_perturbs_only_the_named_action_dims(trained_checkpoints):
    policy, pre, _ = load_policy(trained_checkpoints["vins"], {"search_action_names": ["dx", "dy", "dz"]})
    batch = pre(dict(env_observations()))
    s, g = policy.state(batch), policy.goal(batch)
    candidates = policy.candidates(s, g)
    a0 = policy.bc(s, g)
    assert torch.equal(candidates[:, :, 3], a0[:, None, 3].expand_as(candidates[:, :, 3]))  # BC's gripper command
    assert candidates[:, 1:, :3].sub(a0[:, None, :3]).abs().amax() > 0  # the others are searched
    from vins_lerobot.eval.evaluate import EvalRequest, evaluate

    summary = evaluate(EvalRequest(trained_checkpoints["vins"], n_episodes=2, workers=1,
                                   overrides={"search_action_names": ["dx", "dy", "dz"]}), progress=False)
    assert summary["overrides"] == {"search_action_names": ["dx", "dy", "dz"]}


def test_a_search_margin_keeps_a0_unless_a_candidate_is_clearly_better(trained_checkpoints):
    policy, _, _ = load_policy(trained_checkpoints["vins"], {"search_margin": 0.5})
    scores = torch.tensor([[1.0, 1.4, 0.2], [1.0, 1.6, 1.7], [-2.0, -1.0, -3.0]])
    assert policy.choose(scores).tolist() == [0, 2, 1]
    plain, _, _ = load_policy(trained_checkpoints["vins"])
    assert plain.choose(scores).tolist() == [1, 2, 1]


def test_a_longer_search_horizon_scores_a_candidate_by_v_after_bc_acts_in_the_model(trained_checkpoints):
    # The recursion a horizon of H means: a candidate's score from s is the score, with H - 1, of BC's own action from
    # the state M predicts for it; with H = 1 it is V(M(s, a)).
    policies = {h: load_policy(trained_checkpoints["vins"], {"search_horizon": h})[0] for h in (1, 2, 3)}
    torch.manual_seed(0)
    s, g = torch.randn(2, policies[1].config.state_dim), torch.randn(2, policies[1].config.goal_dim)
    candidates = policies[3].candidates(s, g)
    b, k, _ = candidates.shape
    s1 = policies[1].model(s[:, None].expand(b, k, -1), candidates).reshape(b * k, -1)
    g1 = g[:, None].expand(b, k, -1).reshape(b * k, -1)
    after = policies[1].bc(s1, g1)[:, None]  # BC's action from each predicted state, as a set of one candidate
    torch.testing.assert_close(policies[1].score_candidates(s, g, candidates), policies[1].value(s1, g1).reshape(b, k))
    for h in (2, 3):
        torch.testing.assert_close(policies[h].score_candidates(s, g, candidates),
                                   policies[h - 1].score_candidates(s1, g1, after).reshape(b, k))
    assert not torch.allclose(policies[3].score_candidates(s, g, candidates), policies[1].score_candidates(s, g, candidates))


def test_bad_search_options_are_refused(trained_checkpoints):
    import pytest

    from vins_lerobot.policies.vins.configuration_vins import VinsConfig

    # The action's names are the dataset's (Fetch's preset here), so a name is checked when the policy is built.
    with pytest.raises(ValueError, match=r"search_action_names must be a non-empty subset of \['dx', 'dy', 'dz'"):
        load_policy(trained_checkpoints["vins"], {"search_action_names": ["yaw"]})
    with pytest.raises(ValueError, match="must name some action dims"):
        VinsConfig(search_action_names=[])
    with pytest.raises(ValueError, match="search_margin must be >= 0"):
        VinsConfig(search_margin=-1.0)
    with pytest.raises(ValueError, match="search_horizon must be >= 1"):
        VinsConfig(search_horizon=0)


def test_the_search_takes_the_papers_k_unless_the_preset_or_the_user_says_otherwise(trained_checkpoints):
    from vins_lerobot.policies.vins.configuration_vins import DEFAULT_N_CANDIDATES, VinsConfig

    assert VinsConfig().n_candidates is None  # resolved when the policy is built from the dataset
    fetch, _, _ = load_policy(trained_checkpoints["vins"])  # Fetch's preset leaves k to the paper
    assert fetch.config.n_candidates == DEFAULT_N_CANDIDATES == 200
    assert load_policy(trained_checkpoints["vins"], {"n_candidates": 8})[0].config.n_candidates == 8
    with pytest.raises(ValueError, match="n_candidates must be >= 1"):
        VinsConfig(n_candidates=0)


@pytest.mark.slow
def test_negatives_at_the_search_scale_train_v_alone(push_demos, tmp_path, train_config):
    # With search=auto the negatives draw from V's own stream, so M and pi_BC end bit for bit as without them (M is
    # trained on the real transitions only) and only V differs.
    from vins_lerobot.policies.vins.configuration_vins import VinsConfig
    from vins_lerobot.training.in_memory import train

    runs = {m: train(train_config("vins", push_demos.out, tmp_path / f"m{m}", steps=60, search_holdout=0.0,
                                  action_ns_margin=m), progress=False) for m in (0.0, 1.0)}
    assert "action_ns_loss" in runs[1.0].last_logs and "action_ns_loss" not in runs[0.0].last_logs
    with_it, without = (runs[m].policy.state_dict() for m in (1.0, 0.0))
    for name in with_it:
        same = torch.equal(with_it[name], without[name])
        assert same == (not name.startswith("value")), name  # value. and value_target. differ, nothing else
    with pytest.raises(ValueError, match="must be >= 0"):
        VinsConfig(action_ns_margin=-1.0)
    with pytest.raises(ValueError, match="needs alpha > 0"):
        VinsConfig(action_ns_margin=1.0, alpha=0.0)
