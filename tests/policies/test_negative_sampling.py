"""Negative sampling does its job: off the demonstrations, V falls by about lambda x distance."""

import torch

from vins_lerobot.training.in_memory import load_training_tensors, normalised_tensors, train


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
    with_ns = train(train_config("vins", push_demos.out, tmp_path / "ns", steps=1500, ns_lambda=5.0), progress=False)
    gap, expected = value_gap(with_ns, push_demos.out)
    assert 0.6 * expected < gap < 1.4 * expected, (gap, expected)

    without = train(train_config("vins", push_demos.out, tmp_path / "no_ns", steps=1500, ns_lambda=5.0,
                                 negative_sampling=False), progress=False)
    gap_without, _ = value_gap(without, push_demos.out)
    assert abs(gap_without) < 0.4 * expected, (gap_without, expected)
