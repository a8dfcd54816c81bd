"""Negative sampling does its job: off the demonstrations, V falls by about lambda x distance."""

import pytest
import torch

from vins_lerobot.training.in_memory import (
    frame_rewards,
    load_training_tensors,
    monte_carlo_returns,
    normalised_tensors,
    train,
)


def value_gap(result, dataset_root):
    """Mean V(s) - V(s~) over demonstration states, and mean lambda ||s - s~||."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    policy = result.policy
    ds = LeRobotDataset(f"local/{dataset_root.name}", root=dataset_root)
    data = normalised_tensors(load_training_tensors(ds, policy.config), result.preprocessor)
    s = data[policy.config.state_key][:, 0]
    g = data[policy.config.goal_key][:, 0]
    torch.manual_seed(0)
    with torch.no_grad():
        s_tilde, dist = policy.perturb(s)
        gap = policy.value(s, g) - policy.value(s_tilde, g)
    return gap.mean().item(), (policy.config.ns_lambda * dist).mean().item()


def test_negative_sampling_lowers_value_off_the_demonstrations(push_demos, train_config, tmp_path):
    # The paper's anchor V_target(s) makes the drop relative to V(s) itself (the default's G(s) is tested below).
    with_ns = train(train_config("vins", push_demos.out, tmp_path / "ns", steps=1500, ns_lambda=5.0, ns_anchor="target",
                                 mc_value_weight=0.0),
                    progress=False)
    gap, expected = value_gap(with_ns, push_demos.out)
    assert 0.6 * expected < gap < 1.4 * expected, (gap, expected)

    without = train(train_config("vins", push_demos.out, tmp_path / "no_ns", steps=1500, ns_lambda=5.0,
                                 negative_sampling=False), progress=False)
    gap_without, _ = value_gap(without, push_demos.out)
    assert abs(gap_without) < 0.4 * expected, (gap_without, expected)


def test_the_monte_carlo_anchor_pulls_perturbed_values_to_the_return_minus_lambda_distance(push_demos, train_config,
                                                                                           tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    cfg = train_config("vins", push_demos.out, tmp_path / "mc", steps=1500, ns_lambda=5.0, ns_anchor="mc_return",
                       mc_value_weight=0.0)
    result = train(cfg, progress=False)
    policy = result.policy
    tensors = load_training_tensors(LeRobotDataset("local/fetch_push_6", root=push_demos.out), policy.config)
    data = normalised_tensors(tensors, result.preprocessor)
    s, g = data[policy.config.state_key][:, 0], data[policy.config.goal_key][:, 0]
    mc_return = monte_carlo_returns(frame_rewards(tensors), tensors["episode_index"], 1.0)
    torch.manual_seed(0)
    with torch.no_grad():
        s_tilde, dist = policy.perturb(s)
        residual = policy.value(s_tilde, g) - (mc_return - policy.config.ns_lambda * dist)
    # An absolute target, unlike V_target's: V(s~) lands on G(s) - lambda ||s - s~|| on average.
    assert abs(residual.mean().item()) < 0.25 * (policy.config.ns_lambda * dist).mean().item(), residual.mean()


def test_the_trainer_stacks_the_rest_of_each_episode_s_rewards_for_the_monte_carlo_anchor(push_demos, train_config,
                                                                                           tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vins_lerobot.policies.vins.losses import monte_carlo_return

    ds = LeRobotDataset("local/fetch_push_6", root=push_demos.out)
    cfg = train_config("vins", push_demos.out, tmp_path, ns_anchor="mc_return").policy
    assert cfg.reward_delta_indices == list(range(cfg.horizon))
    tensors = load_training_tensors(ds, cfg)
    table = ds.hf_dataset.with_format("torch")[:]
    expected = monte_carlo_returns(table["next.reward"], table["episode_index"], cfg.gamma)
    stacked = tensors["next.reward"].reshape(len(expected), -1)
    assert stacked.shape[1] == cfg.horizon
    assert torch.equal(monte_carlo_return(stacked, tensors["next.reward_is_pad"], cfg.gamma), expected)
    target = train_config("vins", push_demos.out, tmp_path, ns_anchor="target", mc_value_weight=0.0).policy
    assert target.reward_delta_indices is None  # the paper's losses need r_t only
    assert load_training_tensors(ds, target)["next.reward"].reshape(len(expected), -1).shape[1] == 1


def test_the_monte_carlo_anchor_refuses_a_batch_without_the_episode_s_rewards(push_demos, train_config, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_policy

    ds = LeRobotDataset("local/fetch_push_6", root=push_demos.out)
    cfg = train_config("vins", push_demos.out, tmp_path, ns_anchor="mc_return").policy
    policy = make_policy(cfg, ds_meta=ds.meta)
    tensors = load_training_tensors(ds, cfg)
    batch = {k: v[:8] for k, v in tensors.items() if k != "next.reward_is_pad"}
    with pytest.raises(ValueError, match="reward_delta_indices"):
        policy.forward(batch)


def test_an_unknown_anchor_is_refused(train_config, tmp_path):
    with pytest.raises(ValueError, match="ns_anchor must be one of"):
        train_config("vins", tmp_path, tmp_path, ns_anchor="median")


def test_interpolated_states_lie_between_s_and_s_next_with_interpolated_targets(push_demos, train_config, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_policy

    ds = LeRobotDataset("local/fetch_push_6", root=push_demos.out)
    policy = make_policy(train_config("vins", push_demos.out, tmp_path, interpolate_states=True).policy, ds_meta=ds.meta)
    s, s_next = torch.zeros(3, 25), torch.ones(3, 25)
    g = torch.full((3, 3), 0.5)
    r = torch.tensor([-1.0, -1.0, 0.0])
    terminal = torch.tensor([False, False, True])
    real_next = torch.tensor([True, False, True])
    mc_return = torch.tensor([-4.0, -1.0, 0.0])
    torch.manual_seed(0)
    s2, s_next2, g2, r2, term2, mc_return2 = policy.interpolate(s, s_next, g, r, terminal, real_next, mc_return)
    assert s2.shape == (6, 25) and torch.equal(s2[:3], s) and torch.equal(s_next2, torch.cat([s_next, s_next]))
    b = s2[3:, 0]  # s = 0, s' = 1: the state itself is b
    assert torch.all((0 <= b) & (b <= 1)) and b[1] == 0  # no interpolation past an episode's end
    assert torch.allclose(s2[3:], b[:, None].expand(3, 25))
    assert torch.allclose(r2[3:], (1 - b) * r) and torch.allclose(mc_return2[3:], mc_return - b * r)
    assert torch.equal(term2, torch.cat([terminal, terminal])) and torch.equal(g2, torch.cat([g, g]))
