"""Negative sampling does its job: off the demonstrations, V falls by about lambda x distance."""

import pytest
import torch

from vins_lerobot.policies.transitions import return_to_go
from vins_lerobot.training.in_memory import load_training_tensors, normalised_tensors, train


def value_gap(result, dataset_root):
    """Mean V(s) - V(s~) over demonstration states, and mean lambda ||s - s~||."""
    policy = result.policy
    s, g = policy.demos.state, policy.demos.goal
    torch.manual_seed(0)
    with torch.no_grad():
        s_tilde, dist = policy.perturb(s)
        gap = policy.value(s, g) - policy.value(s_tilde, g)
    return gap.mean().item(), (policy.config.ns_lambda * dist).mean().item()


@pytest.mark.slow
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


@pytest.mark.slow
def test_the_monte_carlo_anchor_pulls_perturbed_values_to_the_return_minus_lambda_distance(push_demos, train_config,
                                                                                           tmp_path):
    cfg = train_config("vins", push_demos.out, tmp_path / "mc", steps=1500, ns_lambda=5.0, ns_anchor="mc_return",
                       mc_value_weight=0.0)
    result = train(cfg, progress=False)
    policy = result.policy
    s, g = policy.demos.state, policy.demos.goal
    mc_return = policy.demos.mc_return
    torch.manual_seed(0)
    with torch.no_grad():
        s_tilde, dist = policy.perturb(s)
        residual = policy.value(s_tilde, g) - (mc_return - policy.config.ns_lambda * dist)
    # An absolute target, unlike V_target's: V(s~) lands on G(s) - lambda ||s - s~|| on average.
    assert abs(residual.mean().item()) < 0.25 * (policy.config.ns_lambda * dist).mean().item(), residual.mean()


def stock_batch(cfg, root, n_frames):
    """One batch as stock lerobot-train makes it: LeRobot's dataset factory, DataLoader and preprocessor."""
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.datasets.factory import make_dataset
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    train_cfg = TrainPipelineConfig(dataset=DatasetConfig(repo_id=f"local/{root.name}", root=str(root)), policy=cfg)
    dataset = make_dataset(train_cfg)
    policy = make_policy(cfg, ds_meta=dataset.meta)
    pre, _ = make_pre_post_processors(cfg, dataset_stats=dataset.meta.stats)
    loader = torch.utils.data.DataLoader(dataset, batch_size=n_frames, shuffle=False)
    return policy, pre(next(iter(loader)))


def test_stock_lerobot_train_and_pipelines_train_give_the_same_transitions_and_returns(push_demos, train_config,
                                                                                        tmp_path):
    """G(s) (and s', r, done) are looked up by frame index, so both loaders feed the losses the same numbers; and
    a stock item is one plain frame (no (s, s') stack, no reward window), as cheap to load as BC's."""
    import pyarrow.parquet as pq
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    root = push_demos.out
    cfg = train_config("vins", root, tmp_path).policy
    assert cfg.observation_delta_indices is None and cfg.reward_delta_indices is None
    stock_policy, stock = stock_batch(cfg, root, 120)
    assert stock["observation.state"].shape == (120, 25)

    ds = LeRobotDataset(f"local/{root.name}", root=root)
    policy = make_policy(train_config("vins", root, tmp_path).policy, ds_meta=ds.meta)
    pre, _ = make_pre_post_processors(policy.config, dataset_stats=ds.meta.stats)
    data = normalised_tensors(load_training_tensors(ds, policy.config), pre)
    ours = policy.transitions({k: v[:120] for k, v in data.items()})
    theirs = stock_policy.transitions(stock)
    for field in ours._fields:
        assert torch.equal(getattr(ours, field), getattr(theirs, field)), field

    # G by hand from the parquet: the rest of each episode's -1 / 0 rewards.
    table = pq.read_table(sorted(root.glob("data/*/*.parquet"))[0]).to_pydict()
    expected = return_to_go(torch.tensor(table["next.reward"]), torch.tensor(table["episode_index"]), 1.0)
    assert torch.equal(theirs.mc_return, expected[:120])
    assert theirs.mc_return[0] == -sum(1 for r, e in zip(table["next.reward"], table["episode_index"], strict=True)
                                        if e == 0 and r < 0)
    assert torch.equal(theirs.s_next[:49], ours.s[1:50]) and not theirs.real_next[49] and theirs.terminal[49]


def test_a_batch_the_policy_cannot_look_up_is_refused(push_demos, train_config, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_policy

    from vins_lerobot.policies.vins.modeling_vins import VinsPolicy

    ds = LeRobotDataset("local/fetch_push_6", root=push_demos.out)
    cfg = train_config("vins", push_demos.out, tmp_path).policy
    policy = make_policy(cfg, ds_meta=ds.meta)
    batch = {k: v[:8] for k, v in load_training_tensors(ds, cfg).items()}
    with pytest.raises(ValueError, match="'index'"):
        policy.forward({k: v for k, v in batch.items() if k != "index"})
    with pytest.raises(ValueError, match="another dataset"):
        policy.forward({**batch, "index": batch["index"] + 10_000})
    with pytest.raises(ValueError, match="state is not the dataset's frame normalised"):  # a raw, unnormalised batch
        policy.forward(batch)
    bare = VinsPolicy(cfg)  # as from_pretrained builds it for acting: no dataset
    with pytest.raises(ValueError, match="built without them"):
        bare.forward(batch)
    assert not any(k.startswith("demos.") for k in policy.state_dict())  # the checkpoint holds no dataset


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
