"""search=auto, the default: VINS searches only where the data shows the search better than BC's own action, and a
refused search is bc itself."""

import json

import numpy as np
import pytest
import torch

from tests.policies.test_policies import checkpoint, env_observations
from vins_lerobot.checkpoints import load_policy
from vins_lerobot.policies.vins.modeling_vins import heldout_episodes
from vins_lerobot.training.in_memory import train


def test_search_off_takes_bcs_action_and_on_or_an_unchosen_auto_searches(trained_checkpoints):
    batch = None
    for fields, searches in (({"search": "off"}, False), ({"search": "on"}, True),
                             ({"search": "auto", "search_chosen": None}, True),
                             ({"search": "auto", "search_chosen": False}, False),
                             ({"search": "auto", "search_chosen": True}, True)):
        policy, pre, _ = load_policy(trained_checkpoints["vins"], fields)
        batch = batch or pre(dict(env_observations()))
        s, g = policy.state(batch), policy.goal(batch)
        policy.reset()
        action = policy.select_action(batch)
        policy.reset()
        expected = policy.search_actions(s, g) if searches else policy.bc(s, g)
        assert policy.config.searches == searches and torch.equal(action, expected), fields
        assert not torch.equal(policy.search_actions(s, g), policy.bc(s, g))  # the two differ: the test can fail


def test_the_held_out_episodes_are_spread_over_the_dataset_and_never_all_of_it():
    episode = torch.arange(10).repeat_interleave(3)
    held = heldout_episodes(episode, 0.2)
    assert torch.unique(episode[held]).tolist() == [2, 7] and held.sum() == 6
    assert heldout_episodes(episode, 0.0).sum() == 0
    assert torch.unique(episode[heldout_episodes(episode, 0.01)]).tolist() == [5]  # at least one
    two = torch.tensor([0, 0, 1, 1])
    assert heldout_episodes(two, 0.9).sum() == 2 and heldout_episodes(torch.zeros(4), 0.5).sum() == 0


def test_v_and_m_do_not_learn_from_the_held_out_episodes(push_demos, train_config, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    cfg = train_config("vins", push_demos.out, tmp_path / "run", search_holdout=0.5)
    cfg.validate()
    dataset = LeRobotDataset(cfg.dataset.repo_id, root=push_demos.out)
    policy = make_policy(cfg.policy, ds_meta=dataset.meta)
    pre, _ = make_pre_post_processors(cfg.policy, dataset_stats=dataset.meta.stats)
    held = policy.heldout
    assert 0 < held.sum() < len(held)
    frames = [dataset[i] for i in range(len(dataset))]
    for rows, learns in ((torch.nonzero(held).flatten()[:16], False), (torch.nonzero(~held).flatten()[:16], True)):
        batch = pre({k: torch.stack([frames[i][k] for i in rows]) for k in ("observation.state",
                                                                           "observation.environment_state", "action",
                                                                           "index")})
        policy.zero_grad()
        loss, logs = policy.forward(batch)
        loss.backward()
        grads = [p.grad for p in [*policy.model.parameters(), *policy.value.parameters()]]
        assert ("model_loss" in logs) == learns and any(g is not None and g.abs().sum() > 0 for g in grads) == learns
        assert policy.bc.net[0].weight.grad.abs().sum() > 0  # pi_BC learns from every frame


def test_pi_bc_of_the_default_vins_is_bc_and_a_refused_search_acts_as_bc(push_demos, train_config, tmp_path):
    bc = train(train_config("bc", push_demos.out, tmp_path / "bc", steps=40), progress=False)
    vins = train(train_config("vins", push_demos.out, tmp_path / "vins", steps=40), progress=False)
    a, b = bc.policy.actor.state_dict(), vins.policy.bc.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    # The search always on keeps the paper's single stream: its pi_BC learns from other minibatches.
    on = train(train_config("vins", push_demos.out, tmp_path / "on", steps=40, search="on"), progress=False)
    assert not all(torch.equal(a[k], v) for k, v in on.policy.bc.state_dict().items())
    policy, pre, post = load_policy(checkpoint(vins.output_dir), {"search_chosen": False})
    bc_policy, bc_pre, bc_post = load_policy(checkpoint(bc.output_dir))
    batch = env_observations()
    assert torch.equal(post(policy.select_action(pre(dict(batch)))), bc_post(bc_policy.select_action(bc_pre(dict(batch)))))


def test_without_an_env_the_checkpoint_records_the_held_out_check_and_it_keeps_only_a_search_that_helps(
        push_demos, train_config, tmp_path):
    default = train(train_config("vins", push_demos.out, tmp_path / "default", steps=20), progress=False)
    config = json.loads((checkpoint(default.output_dir) / "config.json").read_text())
    assert config["search"] == "auto" and config["search_holdout"] == 0.2 and isinstance(config["search_chosen"], bool)
    assert config["search_reason"].startswith("held-out demonstrations (1 episodes, 50 frames V and M did not train on)")
    result = train(train_config("vins", push_demos.out, tmp_path / "run", steps=40, search_holdout=0.5), progress=False)
    policy, demos = result.policy, result.policy.demos
    rows = torch.nonzero(policy.heldout).flatten()

    def expert_actions(s, g, generator=None):  # a search that finds the expert's own action
        return demos.action[rows[torch.cdist(s, demos.state[rows]).argmin(dim=1)]]

    policy.search_actions = expert_actions
    chosen, reason = policy.heldout_search_check()
    assert chosen and reason.endswith("the search")
    policy.search_actions = lambda s, g, generator=None: expert_actions(s, g) + 0.3  # one that moves away from it
    chosen, reason = policy.heldout_search_check()
    assert not chosen and reason.endswith("BC's action")


def test_too_few_held_out_frames_keep_bcs_action(push_demos, train_config, tmp_path):
    result = train(train_config("vins", push_demos.out, tmp_path / "run", steps=20, search_holdout=0.0),
                   progress=False)
    config = json.loads((checkpoint(result.output_dir) / "config.json").read_text())
    assert config["search_chosen"] is False and config["search_reason"].startswith("too few held-out")


@pytest.mark.parametrize("fields, message", [({"search": "sometimes"}, "search must be one of"),
                                             ({"search_holdout": 1.0}, "search_holdout must be a share")])
def test_bad_search_choices_are_refused(fields, message):
    from vins_lerobot.policies.vins.configuration_vins import VinsConfig

    with pytest.raises(ValueError, match=message):
        VinsConfig(**fields)


@pytest.mark.slow
def test_with_an_env_the_validation_episodes_choose_and_v_and_m_see_every_episode(push_demos, train_config, tmp_path):
    import csv

    from lerobot.configs.default import EvalConfig

    from vins_lerobot.eval.learning_curve import dataset_validation, keeps_search

    cfg = train_config("vins", push_demos.out, tmp_path / "run", steps=40)
    cfg.eval_freq, cfg.eval = 20, EvalConfig(n_episodes=4, batch_size=4)
    result = train(cfg, progress=False, validation=dataset_validation(push_demos.out))
    assert result.policy.heldout.sum() == 0 and result.policy.config.search_holdout == 0.0
    with (tmp_path / "run" / "learning_curve.csv").open() as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    for row in rows:
        gain = (row["search_success_rate"] + row["search_final_success_rate"] - row["prior_success_rate"]
                - row["prior_final_success_rate"]) / 2
        assert row["search_gain"] == pytest.approx(gain) and row["search_gain_lower"] <= row["search_gain"]
        confirmed = "confirm_gain" not in row or keeps_search(row["confirm_gain"], row["confirm_gain_lower"])
        assert row["search_chosen"] == float(keeps_search(row["search_gain"], row["search_gain_lower"]) and confirmed)
        kept = "search" if row["search_chosen"] else "prior"
        assert row["success_rate"] == row[f"{kept}_success_rate"]
    config = json.loads((checkpoint(result.output_dir) / "config.json").read_text())
    assert config["search_reason"].startswith("validation at step 40 on 4 episodes")
    assert config["search_chosen"] == bool(rows[-1]["search_chosen"])


@pytest.mark.parametrize("fresh_wins, kept", [(4, True), (0, False)])
def test_a_search_won_on_the_validation_episodes_stands_only_when_fresh_episodes_confirm_it(
        push_demos, trained_checkpoints, tmp_path, fresh_wins, kept):
    from vins_lerobot.eval.learning_curve import LearningCurve
    from vins_lerobot.eval.rollout import EpisodeRecord

    policy, pre, post = load_policy(trained_checkpoints["vins"], {"search": "auto", "search_chosen": None})
    curve = LearningCurve(tmp_path, push_demos.out, policy.config, pre, n_episodes=5)
    assert not set(curve.seeds) & set(curve.confirm_seeds) and len(curve.confirm_seeds) == 5
    rolled = []

    def outcomes(policy, pre, post, seeds=None):  # the search wins 4 of the first 5 episodes, `fresh_wins` of the next
        seeds = curve.seeds if seeds is None else seeds
        rolled.append((policy.config.search_chosen, seeds == curve.confirm_seeds))
        wins = 4 if seeds == curve.seeds else fresh_wins
        won = [policy.config.search_chosen and i < wins for i in range(len(seeds))]  # BC's action: none
        return [EpisodeRecord(s, w, w, None, 0.0, "") for s, w in zip(seeds, won, strict=True)]

    curve.outcomes = outcomes
    row = curve.choose_search(10, policy, pre, post)
    assert rolled == [(True, False), (False, False), (True, True), (False, True)]  # both, on each set of seeds
    assert row["search_gain"] == pytest.approx(0.8) and row["confirm_gain"] == pytest.approx(0.2 * fresh_wins)
    assert policy.config.search_chosen is kept and row["search_chosen"] == float(kept)
    assert row["success_rate"] == (0.8 if kept else 0.0)  # the chosen one's success on the first set
    assert policy.config.search_reason.endswith(
        f"({'confirmed' if kept else 'not confirmed'}): {'the search' if kept else 'BC' + chr(39) + 's action'}")


def test_a_search_lost_on_the_validation_episodes_is_not_rolled_out_again(push_demos, trained_checkpoints, tmp_path):
    from vins_lerobot.eval.learning_curve import LearningCurve
    from vins_lerobot.eval.rollout import EpisodeRecord

    policy, pre, post = load_policy(trained_checkpoints["vins"], {"search": "auto", "search_chosen": None})
    curve = LearningCurve(tmp_path, push_demos.out, policy.config, pre, n_episodes=5)
    curve.outcomes = lambda policy, pre, post, seeds=None: [EpisodeRecord(s, not policy.config.search_chosen, False,
                                                                          None, 0.0, "") for s in curve.seeds]
    row = curve.choose_search(10, policy, pre, post)
    assert "confirm_gain" not in row and policy.config.search_chosen is False
    assert policy.config.search_reason.endswith("gain -50.0 points, 95% lower bound -50.0: BC's action")


def test_validation_keeps_the_search_only_beyond_the_episodes_noise():
    from vins_lerobot.eval.learning_curve import keeps_search, search_gain

    def decide(wins: int, losses: int, n: int) -> bool:
        on = np.array([1.0] * wins + [0.0] * losses + [0.5] * (n - wins - losses))
        off = np.array([0.0] * wins + [1.0] * losses + [0.5] * (n - wins - losses))
        return keeps_search(*search_gain(on, off))

    # 10 episodes: two won outright is within their noise, three is not; one lost among them counts against it
    assert not decide(2, 0, 10) and decide(3, 0, 10) and not decide(3, 1, 10)
    # 100 episodes: a 12-point gain (Fetch Push's) is kept, a 4-point one is not
    assert decide(16, 4, 100) and not decide(6, 2, 100)
    assert not decide(0, 0, 10) and not decide(1, 0, 1)  # no difference, or a single episode: BC's action
    gain, lower = search_gain(np.ones(10), np.zeros(10))
    assert (gain, lower) == (1.0, 1.0)
