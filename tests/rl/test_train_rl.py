"""VINS+RL as a user runs it: a short run, its checkpoints and curve, resume after a kill, bad input."""

import csv
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from tests.pipeline_modules import pipeline
from vins_lerobot.rl.buffer import ReplayBuffer

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--env", "push", "--env_steps", "400", "--n_collect", "100", "--n_inner", "10", "--batch_size", "32",
         "--eval_freq", "100", "--eval.n_episodes", "4", "--n_envs", "2", "--no_progress"]


def train_rl(policy_path, out, *extra):
    return subprocess.run([sys.executable, str(ROOT / "pipelines/train_rl.py"), "--policy.path", str(policy_path),
                           "--output_dir", str(out), *SMALL, *extra], capture_output=True, text=True, timeout=600)


def curve(out: Path) -> list[dict]:
    with (out / "learning_curve.csv").open() as f:
        return list(csv.DictReader(f))


def last_weights(out: Path) -> dict:
    return load_file(str(out / "checkpoints/last/pretrained_model/model.safetensors"))


@pytest.fixture(scope="module")
def full_run(trained_checkpoints, tmp_path_factory):
    out = tmp_path_factory.mktemp("rl") / "run"
    result = train_rl(trained_checkpoints["vins"], out)
    assert result.returncode == 0, result.stderr[-3000:]
    return out, result


@pytest.mark.slow
def test_a_run_writes_the_curve_and_loadable_checkpoints(full_run, push_demos):
    out, result = full_run
    rows = curve(out)
    assert [int(r["env_steps"]) for r in rows] == [0, 100, 200, 300, 400]
    assert [int(r["updates"]) for r in rows] == [0, 10, 20, 30, 40]
    assert all(0.0 <= float(r["success_rate"]) <= 1.0 for r in rows)
    assert (out / "learning_curve.png").is_file()
    assert "env steps/s collecting" in result.stdout and "updates/s" in result.stdout
    # Only the newest checkpoint keeps the replay buffer; it holds the demos and every collected step.
    buffers = sorted(out.glob("checkpoints/[0-9]*/training_state/replay_buffer.safetensors"))
    assert [p.parts[-3] for p in buffers] == ["0000400"]
    n_demo_frames = 6 * 50
    assert len(load_file(str(buffers[0]))["s"]) == n_demo_frames + 400
    # The checkpoint loads in the evaluator, with the RL search (around a = 0, alpha 1) in its config.
    ev = subprocess.run([sys.executable, str(ROOT / "pipelines/evaluate.py"), "--policy.path",
                         str(out / "checkpoints/last/pretrained_model"), "--eval.n_episodes", "2", "--workers", "1",
                         "--no_progress", "--output_dir", str(out / "eval")], capture_output=True, text=True, timeout=600)
    assert ev.returncode == 0, ev.stderr[-2000:]
    from vins_lerobot.checkpoints import load_policy

    policy, _, _ = load_policy(out / "checkpoints/last/pretrained_model")
    assert policy.config.use_bc_prior is False and policy.config.alpha == 1.0


@pytest.mark.slow
def test_the_study_variant_bootstraps_past_the_time_limit_and_keeps_ns(full_run, trained_checkpoints, tmp_path):
    out = tmp_path / "variant"
    result = train_rl(trained_checkpoints["vins"], out, "--env_steps", "100", "--around_bc", "--gamma", "0.98",
                      "--bootstrap_time_limit", "--ns_mu", "1", "--ns_anchor", "mc_return", "--clip_targets")
    assert result.returncode == 0, result.stderr[-3000:]
    from vins_lerobot.checkpoints import load_policy

    policy, _, _ = load_policy(out / "checkpoints/last/pretrained_model")
    assert policy.config.use_bc_prior is True and policy.config.gamma == 0.98
    n_demo_frames = 6 * 50
    collected = load_file(str(out / "checkpoints/0000100/training_state/replay_buffer.safetensors"))["terminal"][n_demo_frames:]
    assert len(collected) == 100 and not collected.any()  # no terminal state at the time limit
    options = json.loads((out / "checkpoints/last/training_state/rl_options.json").read_text())
    assert options["ns_anchor"] == "mc_return" and options["clip_targets"] is True
    default = load_file(str(full_run[0] / "checkpoints/0000400/training_state/replay_buffer.safetensors"))["terminal"]
    assert int(default[n_demo_frames:].sum()) == 400 // 50  # the paper's default: every episode ends V's horizon


def test_an_update_with_ns_adds_l_ns_on_demonstration_states(trained_checkpoints):
    from vins_lerobot.checkpoints import load_policy
    from vins_lerobot.rl.vins_rl import make_optimizer, rl_update

    policy, _, _ = load_policy(trained_checkpoints["vins"])
    d = policy.config.state_dim
    batch = {"s": torch.randn(8, d), "s_next": torch.randn(8, d), "g": torch.randn(8, policy.config.goal_dim),
             "a": torch.rand(8, policy.config.action_dim), "r": -torch.ones(8), "terminal": torch.zeros(8, dtype=torch.bool)}
    optimizer = make_optimizer(policy)
    bc_before = [p.detach().clone() for p in policy.bc.parameters()]
    assert "ns_loss" not in rl_update(policy, optimizer, batch) and "bc_loss" not in rl_update(policy, optimizer, batch)
    assert all(torch.equal(a, b) for a, b in zip(bc_before, policy.bc.parameters(), strict=True))  # Algorithm 3: BC is left
    logs = rl_update(policy, optimizer, batch, demo_batch=batch, ns_mu=1.0)
    assert logs["ns_loss"] > 0 and all(torch.isfinite(torch.tensor(v)) for v in logs.values())
    # Anchored to the demonstration's return instead of V_target(s): a different target, so a different L_ns.
    torch.manual_seed(0)
    target_anchor = rl_update(policy, optimizer, batch, demo_batch=batch, ns_mu=1.0)["ns_loss"]
    torch.manual_seed(0)
    far_below = rl_update(policy, optimizer, batch, demo_batch={**batch, "ns_anchor": torch.full((8,), -1e3)},
                          ns_mu=1.0)
    assert far_below["ns_loss"] > 100 * target_anchor
    # --mc_mu: V's regression on the demonstrations' return, beside TD (and without L_ns).
    with torch.no_grad():
        expected = torch.mean((policy.value(batch["s"], batch["g"]) + 3.0) ** 2).item()
    logs = rl_update(policy, optimizer, batch, demo_batch={**batch, "mc_return": torch.full((8,), -3.0)}, mc_mu=0.5)
    assert logs["mc_loss"] == pytest.approx(expected) and "ns_loss" not in logs
    # --freeze_value: M steps, V (and its target) do not.
    value_before = [p.detach().clone() for p in [*policy.value.parameters(), *policy.value_target.parameters()]]
    model_before = [p.detach().clone() for p in policy.model.parameters()]
    logs = rl_update(policy, make_optimizer(policy, train_value=False), batch, train_value=False)
    assert set(logs) == {"model_loss"}
    assert all(torch.equal(a, b) for a, b in zip(
        value_before, [*policy.value.parameters(), *policy.value_target.parameters()], strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(model_before, policy.model.parameters(), strict=True))
    bc_before = [p.detach().clone() for p in policy.bc.parameters()]
    with torch.no_grad():
        expected = torch.mean((policy.bc(batch["s"], batch["g"]) - batch["a"]) ** 2).item()
    with_bc = make_optimizer(policy, train_bc=True)  # --bc_on_successes
    assert rl_update(policy, with_bc, batch, bc_batch={**batch, "a_label": batch["a"]})["bc_loss"] == pytest.approx(expected)
    assert not all(torch.equal(a, b) for a, b in zip(bc_before, policy.bc.parameters(), strict=True))  # pi_BC stepped


def test_m_can_learn_on_the_dims_v_reads_and_by_v_s_score_of_its_prediction_while_v_stays(trained_checkpoints):
    from vins_lerobot.checkpoints import load_policy
    from vins_lerobot.rl.vins_rl import make_optimizer, rl_update

    policy, _, _ = load_policy(trained_checkpoints["vins"])
    d = policy.config.state_dim
    torch.manual_seed(0)
    batch = {"s": torch.randn(8, d), "s_next": torch.randn(8, d), "g": torch.randn(8, policy.config.goal_dim),
             "a": torch.rand(8, policy.config.action_dim), "r": -torch.ones(8), "terminal": torch.zeros(8, dtype=torch.bool)}
    read = policy.value.state_indices
    unread = torch.tensor([i for i in range(d) if i not in set(read.tolist())])
    with torch.no_grad():
        m_sa = policy.model(batch["s"], batch["a"])
        on_read = torch.linalg.vector_norm(m_sa[:, read] - batch["s_next"][:, read], dim=-1).mean().item()
        expected_vm = torch.mean((policy.value(m_sa, batch["g"]) - policy.value(batch["s_next"], batch["g"])) ** 2).item()
    value_before = [p.detach().clone() for p in policy.value.parameters()]
    frozen = make_optimizer(policy, train_value=False)
    logs = rl_update(policy, frozen, batch, train_value=False, model_value_mu=0.5, model_dims=read)
    assert logs["model_loss"] == pytest.approx(on_read) and logs["value_model_loss"] == pytest.approx(expected_vm)
    assert all(torch.equal(a, b) for a, b in zip(value_before, policy.value.parameters(), strict=True))
    # On the dims V reads only: a next state changed where V does not read leaves L_model as it is.
    elsewhere = {**batch, "s_next": batch["s_next"].index_add(-1, unread, torch.full((8, len(unread)), 5.0))}
    still = torch.optim.SGD(policy.model.parameters(), lr=0.0)  # M as it is: two losses of the same M
    same = rl_update(policy, still, batch, train_value=False, model_dims=read)["model_loss"]
    moved = rl_update(policy, still, elsewhere, train_value=False, model_dims=read)["model_loss"]
    assert moved == pytest.approx(same)


def test_self_imitation_learns_the_demos_expert_labels_and_m_their_executed_actions(trained_checkpoints, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vins_lerobot.checkpoints import load_policy
    from vins_lerobot.data.demos import DemoConfig, make_demos
    from vins_lerobot.data.features import ACTION, EXECUTED_ACTION
    from vins_lerobot.rl.vins_rl import demo_transitions

    noisy = make_demos(DemoConfig(task="push", n=2, seed=3, noise=0.3, out=tmp_path / "noisy"), progress=False).out
    policy, preprocessor, _ = load_policy(trained_checkpoints["vins"])
    demos = demo_transitions(policy, preprocessor, noisy)
    frames = LeRobotDataset("local/noisy", root=noisy).hf_dataset.with_format("torch")[:]
    assert torch.allclose(demos["a_label"], frames[ACTION]) and torch.allclose(demos["a"], frames[EXECUTED_ACTION])
    assert not torch.allclose(demos["a_label"], demos["a"])  # the noise M must see, and pi_BC must not learn
    buffer = ReplayBuffer(len(demos["s"]) + 3, policy.config.state_dim, policy.config.goal_dim, policy.config.action_dim)
    buffer.add(**demos)
    own = {k: v[:3] for k, v in demos.items() if k not in ("a_label", "mc_return")}
    buffer.add(**own)  # an agent's episode: it imitates what it executed
    assert torch.equal(buffer.data["a_label"][-3:], own["a"])


def test_exploration_noise_is_reproducible_and_stays_in_the_demonstrations_range(trained_checkpoints):
    from vins_lerobot.checkpoints import load_policy
    from vins_lerobot.envs.tasks import get_task, make_env
    from vins_lerobot.rl.vins_rl import collect

    policy, pre, post = load_policy(trained_checkpoints["vins"], {"use_bc_prior": True, "search": "off"})
    task = get_task("push")
    envs = [make_env(task) for _ in range(2)]
    low, high = torch.tensor([-0.5, -1.0, -1.0, -1.0]), torch.tensor([0.5, 1.0, 1.0, 0.2])
    plain, noisy, again = (collect(policy, pre, post, task, envs, [11, 12], explore_std=std, action_range=(low, high))
                           for std in (0.0, 0.3, 0.3))
    assert torch.equal(noisy["a"], again["a"]) and torch.equal(noisy["s"], again["s"])  # the same seeds, the same noise
    assert (noisy["a"] >= low).all() and (noisy["a"] <= high).all()  # clipped to the demonstrations' range
    first = policy.bc(plain["s"][:2], plain["g"][:2])
    assert torch.allclose(plain["a"][:2], first)  # without noise, BC's action (the search off)
    assert (noisy["a"][:2] - first).abs().max() > 0.05
    searching, _, _ = load_policy(trained_checkpoints["vins"], {"use_bc_prior": True, "search": "on"})
    by_bc = collect(searching, pre, post, task, envs, [11, 12], by_bc=True)  # --collect_with bc: the search not asked
    assert torch.allclose(by_bc["a"], plain["a"]) and torch.equal(by_bc["s"], plain["s"])


def test_the_agent_acts_as_the_offline_vins_chose_with_search_checkpoint(trained_checkpoints, tmp_path):
    from vins_lerobot.checkpoints import load_policy
    from vins_lerobot.rl.vins_rl import RLConfig, start_overrides

    chose = RLConfig(trained_checkpoints["vins"], tmp_path, around_bc=True, search="checkpoint")
    assert start_overrides(chose) == {"use_bc_prior": True}  # the checkpoint's own search rule
    refused = {"search": "auto", "search_chosen": False}
    assert not load_policy(trained_checkpoints["vins"], {**refused, **start_overrides(chose)})[0].config.searches
    paper = RLConfig(trained_checkpoints["vins"], tmp_path)  # Algorithm 3 searches around a = 0, whatever was chosen
    assert load_policy(trained_checkpoints["vins"], {**refused, **start_overrides(paper)})[0].config.searches


@pytest.mark.slow
def test_v_and_m_change_but_the_bc_prior_does_not(full_run, trained_checkpoints):
    out, _ = full_run
    before = load_file(str(trained_checkpoints["vins"] / "model.safetensors"))
    after = last_weights(out)
    assert all(torch.equal(before[k], after[k]) for k in before if k.startswith("bc."))
    assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith("value."))
    assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith("model."))


@pytest.mark.slow
def test_self_imitation_fits_bc_to_the_demos_and_the_episodes_that_end_at_the_goal(trained_checkpoints, tmp_path):
    out = tmp_path / "self_imitation"
    result = train_rl(trained_checkpoints["vins"], out, "--env_steps", "200", "--around_bc", "--bc_on_successes")
    assert result.returncode == 0, result.stderr[-3000:]
    before = load_file(str(trained_checkpoints["vins"] / "model.safetensors"))
    after = last_weights(out)
    assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith("bc."))
    buffer = load_file(str(out / "checkpoints/last/training_state/replay_buffer.safetensors"))
    n_demo_frames = 6 * 50
    assert buffer["imitate"][:n_demo_frames].all()
    # Collected in lockstep, time-major: (batch, t, env). An episode is imitated iff its last reward is 0.
    imitate, r = (buffer[k][n_demo_frames:].reshape(-1, 50, 2) for k in ("imitate", "r"))
    assert torch.equal(imitate, (r[:, -1:] == 0).expand_as(imitate))
    assert json.loads((out / "checkpoints/last/training_state/rl_options.json").read_text())["bc_on_successes"]


@pytest.mark.slow
@pytest.mark.parametrize("imitate", ["--bc_on_successes", "--bc_on_demos"])
def test_from_the_default_with_v_frozen_only_bc_and_m_learn_and_each_point_keeps_its_episodes(
        imitate, trained_checkpoints, tmp_path):
    out = tmp_path / "own_successes"
    result = train_rl(trained_checkpoints["vins"], out, "--env_steps", "200", "--around_bc", "--search", "checkpoint",
                      "--freeze_value", imitate, "--explore_std", "0.1", "--collect_with", "bc")
    assert result.returncode == 0, result.stderr[-3000:]
    before, after = load_file(str(trained_checkpoints["vins"] / "model.safetensors")), last_weights(out)
    assert all(torch.equal(before[k], after[k]) for k in before if k.startswith("value."))
    for part in ("bc.", "model."):
        assert any(not torch.equal(before[k], after[k]) for k in before if k.startswith(part))
    points = json.loads((out / "checkpoints/last/training_state/learning_curve.json").read_text())
    assert [len(p["episodes"]["success"]) for p in points] == [4, 4, 4]  # paired differences need them
    assert "episodes" not in curve(out)[0]  # the CSV keeps the rates
    options = json.loads((out / "checkpoints/last/training_state/rl_options.json").read_text())
    assert options["search"] == "checkpoint" and options["collect_with"] == "bc" and options["explore_std"] == 0.1


@pytest.mark.slow
def test_a_killed_run_resumes_with_the_same_curve_and_weights(full_run, trained_checkpoints, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, str(ROOT / "pipelines/train_rl.py"), "--policy.path", str(trained_checkpoints["vins"]),
           "--output_dir", str(out), *SMALL]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while not (out / "checkpoints/0000200").is_dir() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out / "checkpoints/0000200").is_dir() and not (out / "checkpoints/0000400").exists()
    resumed = train_rl(trained_checkpoints["vins"], out)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "resuming from" in resumed.stdout
    assert curve(out) == curve(full_run[0])  # no duplicated or missing point, the same numbers
    full = last_weights(full_run[0])
    assert all(torch.equal(full[k], v) for k, v in last_weights(out).items())


@pytest.mark.slow
def test_resuming_with_other_options_is_refused_and_leaves_the_run_alone(full_run, trained_checkpoints):
    out = full_run[0]
    before = curve(out)
    result = train_rl(trained_checkpoints["vins"], out, "--ns_mu", "1", "--seed", "3")
    assert result.returncode == 2, result.stderr[-2000:]
    last = result.stderr.strip().splitlines()[-1]
    assert "started with other options" in last and "--ns_mu 0.0 -> 1.0" in last and "--seed 0 -> 3" in last
    assert curve(out) == before
    # A run saved before an option existed resumes: the missing option counts as its default.
    saved = out / "checkpoints/last/training_state/rl_options.json"
    options = saved.read_text()
    saved.write_text(json.dumps({k: v for k, v in json.loads(options).items() if k != "clip_targets"}))
    try:
        assert train_rl(trained_checkpoints["vins"], out).returncode == 0 and curve(out) == before
    finally:
        saved.write_text(options)


def test_the_buffer_appends_samples_and_round_trips(tmp_path):
    buf = ReplayBuffer(capacity=5, state_dim=2, goal_dim=1, action_dim=1)
    block = {"s": torch.arange(6.).reshape(3, 2), "s_next": torch.zeros(3, 2), "g": torch.ones(3, 1),
             "a": torch.zeros(3, 1), "r": -torch.ones(3), "terminal": torch.tensor([False, False, True])}
    buf.add(**block)
    assert buf.size == 3 and torch.equal(buf.data["s"][:3], block["s"])
    assert set(buf.sample(7)["s"][:, 0].tolist()) <= {0.0, 2.0, 4.0}
    assert set(buf.sample(20, end=2)["s"][:, 0].tolist()) == {0.0, 2.0}  # the demonstrations come first
    with pytest.raises(ValueError, match="full"):
        buf.add(**block)
    buf.save(tmp_path / "b.safetensors")
    again = ReplayBuffer.load(tmp_path / "b.safetensors", extra_capacity=4)
    assert again.size == 3 and again.capacity == 7 and torch.equal(again.data["terminal"][:3], block["terminal"])
    assert not again.data["imitate"].any()  # a block without the field is not imitated
    again.add(**{k: v[:2] for k, v in block.items()}, imitate=torch.tensor([False, True]))
    assert again.imitation_indices().tolist() == [4]
    assert set(again.sample(10, among=again.imitation_indices())["s"][:, 0].tolist()) == {2.0}


def test_her_relabels_each_transition_with_a_later_achieved_goal_and_its_reward():
    import numpy as np

    from vins_lerobot.rl.vins_rl import relabelled

    steps, n = 4, 2  # two episodes of 4 steps; episode 1's object moves 0.1 a step along x, episode 0's stays
    achieved = np.zeros((steps, n, 3))
    achieved[:, 1, 0] = 0.1 * np.arange(1, steps + 1)
    rows = steps * n
    block = {"s": torch.arange(rows, dtype=torch.float32)[:, None], "s_next": torch.zeros(rows, 1),
             "g": torch.full((rows, 3), 9.0), "a": torch.zeros(rows, 4), "r": -torch.ones(rows),
             "terminal": torch.zeros(rows, dtype=torch.bool), "imitate": torch.ones(rows, dtype=torch.bool)}
    reward = lambda a, g, info: -(np.linalg.norm(a - g, axis=-1) > 0.05).astype(np.float32)  # noqa: E731  Fetch's
    out = relabelled(block, achieved, 3, reward, lambda g: torch.as_tensor(g, dtype=torch.float32),
                     np.random.default_rng(0))
    assert len(out["s"]) == 4 * rows and torch.equal(out["s"][rows:2 * rows], block["s"])
    copy = {k: v[rows:] for k, v in out.items()}
    t, episode = np.tile(np.repeat(np.arange(steps), n), 3), np.tile(np.arange(n), 3 * steps)
    goal_x = copy["g"][:, 0].numpy()
    assert (goal_x[episode == 0] == 0).all()  # the object never moved: every relabelled goal is where it lies
    later = np.round(goal_x[episode == 1] / 0.1) - 1  # the step whose achieved goal was taken
    assert (later >= t[episode == 1]).all()  # the future, never the past
    assert torch.equal(copy["r"], torch.as_tensor(reward(achieved[t, episode], copy["g"].numpy(), {})))
    assert (copy["r"][torch.as_tensor(episode == 0)] == 0).all() and not copy["imitate"].any()


@pytest.mark.slow
def test_a_run_with_her_stores_the_relabelled_copies(trained_checkpoints, tmp_path):
    out = tmp_path / "her"
    result = train_rl(trained_checkpoints["vins"], out, "--her_k", "2", "--env_steps", "100")
    assert result.returncode == 0, result.stderr[-2000:]
    stored = load_file(str(out / "checkpoints/last/training_state/replay_buffer.safetensors"))
    demos = 6 * 50  # the shared Push dataset's frames come first
    assert len(stored["s"]) == demos + 3 * 100 and torch.equal(stored["s"][demos:demos + 100], stored["s"][demos + 100:demos + 200])
    assert not stored["imitate"][demos + 100:].any()


@pytest.mark.slow
@pytest.mark.parametrize("case", ["bc_checkpoint", "zero_steps", "wrong_env", "not_a_checkpoint", "partial_stage",
                                  "partial_last_stage", "bootstrap_without_discount", "negative_ns_mu", "gamma_above_1",
                                  "unknown_ns_anchor", "clip_without_discount", "self_imitation_around_zero",
                                  "negative_her_k", "frozen_value_with_td_options"])
def test_bad_input_exits_2_before_any_work(case, trained_checkpoints, tmp_path, capsys):
    out = tmp_path / "out"
    path, extra, message = {
        "bc_checkpoint": (trained_checkpoints["bc"], [], "starts from a vins checkpoint"),
        "zero_steps": (trained_checkpoints["vins"], ["--env_steps", "0"], "--env_steps must be positive"),
        "wrong_env": (trained_checkpoints["vins"], ["--env", "reach"], "another task"),
        "not_a_checkpoint": (tmp_path, [], "is not a policy checkpoint"),
        "partial_stage": (trained_checkpoints["vins"], ["--n_collect", "150"], "whole episodes"),
        "partial_last_stage": (trained_checkpoints["vins"], ["--env_steps", "450"], "multiple of --n_collect"),
        "bootstrap_without_discount": (trained_checkpoints["vins"], ["--bootstrap_time_limit"], "needs --gamma < 1"),
        "negative_ns_mu": (trained_checkpoints["vins"], ["--ns_mu", "-1"], "--ns_mu must be a number >= 0"),
        "gamma_above_1": (trained_checkpoints["vins"], ["--gamma", "1.5"], "--gamma must be in [0, 1]"),
        "unknown_ns_anchor": (trained_checkpoints["vins"], ["--ns_anchor", "zero"], "--ns_anchor must be one of ('target', 'mc_return'), got 'zero'"),
        "clip_without_discount": (trained_checkpoints["vins"], ["--clip_targets"], "--clip_targets needs --gamma < 1"),
        "self_imitation_around_zero": (trained_checkpoints["vins"], ["--bc_on_successes"], "needs --around_bc"),
        "negative_her_k": (trained_checkpoints["vins"], ["--her_k", "-1"], "--her_k must be >= 0"),
        "frozen_value_with_td_options": (trained_checkpoints["vins"], ["--freeze_value", "--gamma", "0.98",
                                                                       "--bootstrap_time_limit", "--clip_targets"],
                                         "so --gamma, --bootstrap_time_limit, --clip_targets (which only train V)"),
    }[case]
    if case in ("bc_checkpoint", "not_a_checkpoint"):  # a whole process: its exit status and last line
        result = train_rl(path, out, *extra)
        returncode, stderr = result.returncode, result.stderr
    else:  # the CLI's own main, in this process: the same parsing and checks without a new interpreter's imports
        returncode, stderr = train_rl_in_process(path, out, *extra, capsys=capsys)
    assert returncode == 2, stderr[-2000:]
    assert message in stderr.strip().splitlines()[-1]
    assert not out.exists()


def train_rl_in_process(policy_path, out, *extra, capsys) -> tuple[int, str]:
    cli = pipeline("train_rl")
    try:
        returncode = cli.main(["--policy.path", str(policy_path), "--output_dir", str(out), *SMALL, *extra])
    except SystemExit as e:  # argparse's refusals
        returncode = e.code
    return returncode, capsys.readouterr().err


@pytest.mark.parametrize(("options", "message"), [
    ({"search": "sometimes"}, "--search must be one of ('on', 'checkpoint'), got 'sometimes'"),
    ({"search": "checkpoint"}, "--search checkpoint acts as the offline VINS chose"),
    ({"explore_std": -0.1}, "--explore_std must be a number >= 0"),
    ({"collect_with": "expert"}, "--collect_with must be one of ('policy', 'bc'), got 'expert'"),
    ({"collect_with": "bc"}, "--collect_with bc collects with pi_BC's action; it needs --around_bc"),
    ({"around_bc": True, "bc_on_successes": True, "bc_on_demos": True}, "two choices of what pi_BC fits; pass one"),
    ({"bc_on_demos": True}, "--bc_on_demos trains the BC prior the search starts from; it needs --around_bc"),
    ({"model_value_mu": 1.0}, "--model_value_mu trains M through V's score of its prediction; it needs --freeze_value"),
    ({"model_value_mu": float("nan"), "freeze_value": True}, "--model_value_mu must be a number >= 0, got nan"),
    ({"model_loss_dims": "some"}, "--model_loss_dims must be one of ('all', 'value'), got 'some'"),
])
def test_the_options_from_the_default_refuse_what_cannot_work_before_any_work(options, message, tmp_path):
    from vins_lerobot.rl.vins_rl import RLConfig, RLError, validate

    with pytest.raises(RLError, match=re.escape(message)):
        validate(RLConfig(tmp_path / "no_checkpoint", tmp_path / "out", env_steps=1000, **options))
    assert not (tmp_path / "out").exists()
