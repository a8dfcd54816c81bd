"""VINS+RL (Algorithm 3 of Luo, Xu, Ma 2020): initialised from an offline VINS checkpoint, the agent
collects n_t env steps per stage with its induced policy, adds them to a replay buffer that starts with
the demonstrations, then runs N_inner minibatch updates of V (TD only, target network) and of M.

Checkpoints use LeRobot's layout (`checkpoints/<env steps>/pretrained_model` + `training_state`, with
the replay buffer and the learning curve beside the optimizer and RNG states), so `pipelines/evaluate.py`
and `lerobot-eval` load them, and a killed run resumes from the last one with nothing lost or repeated.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from vins_lerobot.atomic import writing_folder
from vins_lerobot.envs.tasks import get_task, make_env
from vins_lerobot.eval.rollout import PolicyActor
from vins_lerobot.outputs import save_figure, write_csv
from vins_lerobot.policies.vins.configuration_vins import NS_ANCHORS
from vins_lerobot.rl.buffer import ReplayBuffer
from vins_lerobot.seeds import RL_SEED_STREAM

BUFFER_FILE = "replay_buffer.safetensors"
CURVE_FILE = "learning_curve.json"
OPTIONS_FILE = "rl_options.json"
# What a resumed run must share with the run it continues (--env_steps may grow).
FLAG_OF = {"task": "--env", "eval_episodes": "--eval.n_episodes"}  # RLConfig fields spelled otherwise on the CLI


def flag(field: str) -> str:
    return FLAG_OF.get(field, f"--{field}")


RESUME_OPTIONS = ("task", "around_bc", "alpha", "n_collect", "n_inner", "batch_size", "eval_freq", "eval_episodes",
                  "n_envs", "seed", "gamma", "bootstrap_time_limit", "ns_mu", "ns_anchor", "clip_targets",
                  "bc_on_successes", "her_k", "mc_mu", "freeze_value", "search", "explore_std", "collect_with",
                  "bc_on_demos", "model_value_mu", "model_loss_dims")
SEARCH_CHOICES = ("on", "checkpoint")
COLLECTORS = ("policy", "bc")
MODEL_LOSS_DIMS = ("all", "value")


class RLError(ValueError):
    """Bad input, found before any work is done."""


@dataclass
class RLConfig:
    policy_path: Path  # an offline vins pretrained_model
    output_dir: Path
    task: str | None = None  # default: the policy's dataset's
    env_steps: int = 100_000
    around_bc: bool = False  # search around pi_BC(s) instead of a = 0 (the paper's RL phase searches around 0)
    # "on": the agent acts by the search (Algorithm 3); "checkpoint": as the offline VINS's search=auto chose, the
    # search or BC's action (around BC only), so VINS+RL starts from the policy `vins` gives
    search: str = "on"
    alpha: float | None = None  # search radius; default 1.0 around 0, the checkpoint's own around BC
    n_collect: int = 1000  # n_t: env steps per stage
    n_inner: int = 500  # N_inner: minibatch updates of V and M per stage
    batch_size: int = 256
    eval_freq: int = 5000  # env steps between evaluations (and checkpoints)
    eval_episodes: int = 50
    n_envs: int = 10  # episodes collected in lockstep
    gamma: float | None = None  # TD discount in the RL phase; default: the checkpoint's
    bootstrap_time_limit: bool = False  # the time limit is not a terminal state: bootstrap V past it
    ns_mu: float = 0.0  # > 0 keeps mu x L_ns on demonstration states (the paper uses none in the RL phase)
    ns_anchor: str = "target"  # L_ns anchored to V_target(s), or to the demonstration's return ("mc_return")
    clip_targets: bool = False  # clip TD targets and L_ns anchors to [-1 / (1 - gamma), 0], as HER does
    # > 0 keeps mu x L_mc, V's regression on the demonstrations' discounted return, which the offline profile trains
    # V with (mc_value_weight) and TD alone lets drift (not in the paper)
    mc_mu: float = 0.0
    # V stays the offline one and only M (and pi_BC with bc_on_successes) learns from interaction (not in the paper):
    # on Push, V's TD updates lost points from the standard-profile start, where with V frozen it held (docs/rl.md)
    freeze_value: bool = False
    # Self-imitation (not in the paper): pi_BC also fits the demonstrations and the agent's episodes that end at
    # the goal, so the search around BC starts from what has worked; needs around_bc.
    bc_on_successes: bool = False
    # The control of self-imitation: pi_BC takes the same L_bc steps on the demonstrations alone, so what the agent's
    # own episodes add is the difference between the two (needs around_bc)
    bc_on_demos: bool = False
    # Goal relabelling (HER's "future" strategy, not in the paper): each collected transition is also stored her_k
    # times with the goal an achieved goal of a later step of its episode, and the reward that goal gives.
    her_k: int = 0
    # Gaussian noise on each collected action, its std this fraction of half the demonstrations' range of each action
    # dim, clipped to that range: other actions than its own for self-imitation to keep where they end at the goal
    # (not in the paper; evaluation acts without it)
    explore_std: float = 0.0
    # "policy": the collected episodes act as the agent does; "bc": by pi_BC's action alone (plus explore_std), so
    # self-imitation learns from BC's own successes and not the search's corrections, which the search around the
    # new prior would apply a second time (not in the paper; evaluation acts as the agent does)
    collect_with: str = "policy"
    # > 0 adds mu x L_vm, (V(M(s, a)) - V(s'))^2, to M's loss: M learns the agent's states as V scores them (not in
    # the paper; needs freeze_value, so the term trains M alone)
    model_value_mu: float = 0.0
    # "value": L_model on the dims V reads only, where the agent's states put most of M's error on dims V never reads
    # (the block's rotation, whose normalised scale the demonstrations make tiny); needs search_horizon 1
    model_loss_dims: str = "all"
    seed: int = 0
    dataset_root: Path | None = None  # the demonstrations; default: the checkpoint's training dataset


def validate(cfg: RLConfig) -> tuple:
    """Every check that needs no rollout; returns the task and the demonstrations' root."""
    from vins_lerobot.checkpoints import (
        CheckpointError,
        check_checkpoint,
        check_policy_matches_task,
        checkpoint_dataset_root,
    )
    from vins_lerobot.data.check import IncompleteDatasetError, dataset_env_id, require_complete_dataset

    if cfg.env_steps <= 0:
        raise RLError(f"--env_steps must be positive, got {cfg.env_steps}")
    for name in ("n_collect", "n_inner", "batch_size", "eval_freq", "eval_episodes", "n_envs"):
        if getattr(cfg, name) <= 0:
            raise RLError(f"{flag(name)} must be positive, got {getattr(cfg, name)}")
    if cfg.gamma is not None and not 0 <= cfg.gamma <= 1:
        raise RLError(f"--gamma must be in [0, 1], got {cfg.gamma}")
    for name in ("ns_mu", "mc_mu", "explore_std", "model_value_mu"):
        if not math.isfinite(getattr(cfg, name)) or getattr(cfg, name) < 0:
            raise RLError(f"--{name} must be a number >= 0, got {getattr(cfg, name)}")
    if cfg.alpha is not None and (not math.isfinite(cfg.alpha) or cfg.alpha <= 0):
        raise RLError(f"--alpha must be a search radius > 0, got {cfg.alpha}")
    if cfg.ns_anchor == "mc_return" and cfg.ns_mu <= 0:
        raise RLError("--ns_anchor mc_return anchors the L_ns term, which --ns_mu 0 turns off; pass --ns_mu (e.g. 1)")
    if cfg.ns_anchor not in NS_ANCHORS:
        raise RLError(f"--ns_anchor must be one of {NS_ANCHORS}, got {cfg.ns_anchor!r}")
    value_options = {"--ns_mu": cfg.ns_mu > 0, "--mc_mu": cfg.mc_mu > 0, "--her_k": cfg.her_k > 0,
                     "--gamma": cfg.gamma is not None, "--bootstrap_time_limit": cfg.bootstrap_time_limit,
                     "--clip_targets": cfg.clip_targets}
    if cfg.freeze_value and (given := [name for name, on in value_options.items() if on]):
        raise RLError(f"--freeze_value keeps V as it is, so {', '.join(given)} (which only train V) do nothing:"
                      " drop them or --freeze_value")
    if cfg.bootstrap_time_limit and (cfg.gamma is None or cfg.gamma >= 1):
        raise RLError("--bootstrap_time_limit needs --gamma < 1 (with gamma = 1 a state that never reaches the goal"
                      " has no finite value); e.g. --gamma 0.98")
    if cfg.clip_targets and (cfg.gamma is None or cfg.gamma >= 1):
        raise RLError("--clip_targets needs --gamma < 1 (it clips to [-1 / (1 - gamma), 0]); e.g. --gamma 0.98")
    if cfg.search not in SEARCH_CHOICES:
        raise RLError(f"--search must be one of {SEARCH_CHOICES}, got {cfg.search!r}")
    if cfg.collect_with not in COLLECTORS:
        raise RLError(f"--collect_with must be one of {COLLECTORS}, got {cfg.collect_with!r}")
    if cfg.collect_with == "bc" and not cfg.around_bc:
        raise RLError("--collect_with bc collects with pi_BC's action; it needs --around_bc (the agent's prior)")
    if cfg.search == "checkpoint" and not cfg.around_bc:
        raise RLError("--search checkpoint acts as the offline VINS chose, the search or BC's action; it needs"
                      " --around_bc (around a = 0 there is no BC action to keep)")
    for name in ("bc_on_successes", "bc_on_demos"):
        if getattr(cfg, name) and not cfg.around_bc:
            raise RLError(f"--{name} trains the BC prior the search starts from; it needs --around_bc")
    if cfg.bc_on_successes and cfg.bc_on_demos:
        raise RLError("--bc_on_successes and --bc_on_demos are two choices of what pi_BC fits; pass one")
    if cfg.model_value_mu > 0 and not cfg.freeze_value:
        raise RLError("--model_value_mu trains M through V's score of its prediction; it needs --freeze_value (else"
                      " the term would train V too)")
    if cfg.model_loss_dims not in MODEL_LOSS_DIMS:
        raise RLError(f"--model_loss_dims must be one of {MODEL_LOSS_DIMS}, got {cfg.model_loss_dims!r}")
    if cfg.her_k < 0:
        raise RLError(f"--her_k must be >= 0 (relabelled copies of each transition), got {cfg.her_k}")
    try:
        config = check_checkpoint(cfg.policy_path)
    except CheckpointError as e:
        raise RLError(str(e)) from None
    if config.get("type") != "vins":
        raise RLError(f"VINS+RL starts from a vins checkpoint (its V and M); {cfg.policy_path} is a"
                      f" {config.get('type')!r} policy")
    root = cfg.dataset_root or checkpoint_dataset_root(Path(cfg.policy_path))
    if root is None or not (Path(root) / "meta/info.json").is_file():
        raise RLError(f"the demonstrations are not found at {root}; pass --dataset.root")
    try:
        root = require_complete_dataset(root)
        task = get_task(cfg.task or dataset_env_id(root) or "")
        check_policy_matches_task(config, task, Path(cfg.policy_path))
    except (CheckpointError, IncompleteDatasetError, ValueError) as e:
        raise RLError(str(e)) from None
    if cfg.model_loss_dims == "value" and config.get("search_horizon", 1) != 1:
        raise RLError(f"--model_loss_dims value trains M only on the dims V reads, but {cfg.policy_path} searches"
                      f" {config.get('search_horizon')} steps through M, which reads them all: drop --model_loss_dims")
    if cfg.her_k and (not task.relabels_goals or config.get("reward", "success") != "success"):
        raise RLError(f"--her_k relabels goals with the success reward of a goal-conditioned Fetch task; {task.env_id}"
                      f" with reward={config.get('reward', 'success')!r} has no such reward: drop --her_k")
    steps = task.episode_steps  # collection is in whole episodes: the env's time limit
    if cfg.n_collect % (cfg.n_envs * steps):
        raise RLError(f"--n_collect must be a multiple of n_envs x {steps} = {cfg.n_envs * steps} (whole episodes"
                      f" of {task.env_id} per stage), got {cfg.n_collect}")
    if cfg.env_steps % cfg.n_collect:
        raise RLError(f"--env_steps must be a multiple of --n_collect ({cfg.n_collect}), got {cfg.env_steps}")
    if cfg.eval_freq % cfg.n_collect:
        raise RLError(f"--eval_freq must be a multiple of --n_collect ({cfg.n_collect}), got {cfg.eval_freq}")
    out = Path(cfg.output_dir)
    if out.exists() and not (out / "checkpoints" / "last").is_dir() and any(out.iterdir()):
        raise RLError(f"--output_dir {out} exists and holds no VINS+RL checkpoint; pick a new folder")
    from vins_lerobot.disk import unwritable

    if reason := unwritable(out / "checkpoints"):
        raise RLError(f"--output_dir {out} cannot be written ({reason}); choose another --output_dir")
    refuse_other_options(out, resume_options(cfg, task), RLConfig)
    return task, Path(root)


def refuse_other_options(out: Path, now: dict, config_class) -> None:
    """Refuse to resume the run in `out` with options other than those it started with (`now`, by field);
    an option newer than the run counts as the config class's default."""
    saved = out / "checkpoints" / "last" / "training_state" / OPTIONS_FILE
    if not saved.is_file():
        return
    before = json.loads(saved.read_text())
    defaults = {k: f.default for k, f in config_class.__dataclass_fields__.items()}
    changed = [f"{flag(k)} {before.get(k, defaults.get(k))} -> {v}" for k, v in now.items()
               if before.get(k, defaults.get(k)) != v]
    if changed:
        raise RLError(f"--output_dir {out} holds a run started with other options ({', '.join(changed)});"
                      " resume it with the same options, or pick a new folder")


def resume_options(cfg: RLConfig, task) -> dict:
    return {**{k: getattr(cfg, k) for k in RESUME_OPTIONS}, "task": task.name}


def demo_transitions(policy, preprocessor, root: Path) -> dict[str, torch.Tensor]:
    """The demonstrations as (s, a, r, s', terminal, g), normalised as the policy sees them, and each
    frame's discounted return G (not a buffer field: the NS anchor of `ns_anchor=mc_return`)."""
    from vins_lerobot.data.check import IncompleteDatasetError, require_complete_dataset
    from vins_lerobot.policies.transitions import DatasetTransitions

    c = policy.config
    try:
        root = require_complete_dataset(root)
    except IncompleteDatasetError as e:
        raise RLError(str(e)) from None
    demos = DatasetTransitions(root, c.state_keys, c.goal_key, preprocessor, c.gamma, c.reward)
    states = demos.state
    return {"s": states, "s_next": states[demos.next_row], "g": demos.goal,
            "a": demos.executed_action if demos.executed_action is not None else demos.action, "a_label": demos.action,
            "r": demos.reward, "terminal": demos.done | ~demos.real_next,
            "imitate": torch.ones(len(states), dtype=torch.bool), "mc_return": demos.mc_return}


def action_range_of(demos: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """The demonstrations' normalised action range per dim, labels and executed actions together."""
    actions = torch.cat([demos["a_label"], demos["a"]])
    return actions.min(dim=0).values, actions.max(dim=0).values


def rl_update(policy, optimizer, batch: dict[str, torch.Tensor], demo_batch: dict[str, torch.Tensor] | None = None,
              ns_mu: float = 0.0, v_min: float | None = None,
              bc_batch: dict[str, torch.Tensor] | None = None, mc_mu: float = 0.0,
              train_value: bool = True, model_value_mu: float = 0.0,
              model_dims: torch.Tensor | None = None) -> dict[str, float]:
    """One minibatch of Algorithm 3: V by TD alone (RL collects its own bad states), then V_target, then M.
    With ns_mu > 0, V also keeps mu x L_ns on a minibatch of demonstration states (anchored to their return where
    demo_batch has "ns_anchor"); with mc_mu > 0, mu x L_mc on their return ("mc_return"); with v_min, the TD
    targets and L_ns anchors are clipped to [v_min, 0]; with bc_batch, pi_BC takes an L_bc step on it. Without
    train_value (--freeze_value), V takes no step at all. With model_value_mu > 0, M also takes mu x L_vm; with
    model_dims, L_model is on those dims only."""
    from vins_lerobot.policies.vins import losses

    m_sa = policy.model(batch["s"], batch["a"])
    dims = policy.model.predicted_indices if model_dims is None else model_dims
    l_model = losses.model_loss(m_sa[:, dims], batch["s_next"][:, dims])
    loss, l_td, l_ns, l_mc, l_vm = l_model, None, None, None, None
    if model_value_mu > 0:
        with torch.no_grad():
            v_next = policy.value(batch["s_next"], batch["g"])
        l_vm = losses.value_aware_model_loss(policy.value(m_sa, batch["g"]), v_next)
        loss = loss + model_value_mu * l_vm
    if train_value:
        _, l_td = policy.value_and_td_loss(batch["s"], batch["g"], batch["r"], batch["s_next"], batch["terminal"],
                                           v_min)
        l_ns = (policy.ns_loss(demo_batch["s"], demo_batch["g"], anchor=demo_batch.get("ns_anchor"), v_min=v_min)
                if ns_mu > 0 else None)
        l_value = losses.value_loss(l_td, l_ns, ns_mu)
        if mc_mu > 0:
            v_demo = policy.value(demo_batch["s"], demo_batch["g"])
            l_mc = losses.monte_carlo_value_loss(v_demo, demo_batch["mc_return"])
            l_value = l_value + mc_mu * l_mc
        loss = loss + l_value
    l_bc = None
    if bc_batch is not None:
        l_bc = losses.bc_loss(policy.bc(bc_batch["s"], bc_batch["g"]), bc_batch["a_label"])
        loss = loss + l_bc
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    if train_value:
        policy.update()
    logs = {"model_loss": l_model.item()}
    for name, value in (("td_loss", l_td), ("ns_loss", l_ns), ("mc_loss", l_mc), ("bc_loss", l_bc),
                        ("value_model_loss", l_vm)):
        if value is not None:
            logs[name] = value.item()
    return logs


@torch.no_grad()
def collect(policy, preprocessor, postprocessor, task, envs, seeds: list[int],
            bootstrap_time_limit: bool = False, her_k: int = 0, explore_std: float = 0.0,
            action_range: tuple[torch.Tensor, torch.Tensor] | None = None, by_bc: bool = False) -> dict[str, torch.Tensor]:
    """One batch of whole episodes in lockstep with the induced policy (by_bc: pi_BC's action; with explore_std, plus
    noise of that fraction of half the demonstrations' `action_range`, normalised (low, high) per dim),
    through the evaluator's loop; their transitions, normalised. The reward is the policy's own (the paper's -1 a
    step until success, or the env's with reward="dataset"). With her_k, each transition is followed by its her_k
    relabelled copies (`relabelled`)."""
    from vins_lerobot.data.features import observation_batch
    from vins_lerobot.eval.rollout import run_episodes

    c = policy.config
    out: dict[str, list] = {k: [] for k in ("s", "s_next", "g", "a", "r", "terminal")}
    ended_at_goal, achieved = [], []

    def record(t: int, batch: dict, action: torch.Tensor, steps: list) -> None:
        next_batch = preprocessor(observation_batch(task, [s[0] for s in steps]))
        out["s"].append(policy.state(batch))
        out["s_next"].append(policy.state(next_batch))
        out["g"].append(policy.goal(batch))
        out["a"].append(action)
        out["r"].append(torch.tensor([float(s[1]) if c.reward == "dataset" else float(task.success(s[4])) - 1.0
                                      for s in steps]))
        # Either the time limit ends V's horizon, or (bootstrap_time_limit) s' is an ordinary next state.
        out["terminal"].append(torch.full((len(envs),), t == task.episode_steps - 1 and not bootstrap_time_limit))
        ended_at_goal[:] = [task.success(s[4]) for s in steps]
        if her_k:
            achieved.append(np.stack([s[0]["achieved_goal"] for s in steps]))

    # A fresh search noise for every batch, reproducible from its seeds.
    actor = (ExploringActor(policy, preprocessor, postprocessor, explore_std, action_range, seeds[0], by_bc)
             if explore_std > 0 or by_bc else PolicyActor(policy, preprocessor, postprocessor))
    run_episodes(actor, task, seeds, envs=envs, on_step=record, reset_seed=seeds[0])
    out["imitate"] = [torch.tensor(ended_at_goal)] * task.episode_steps
    block = {k: torch.cat(v) for k, v in out.items()}
    if her_k:
        def normalised_goal(raw: np.ndarray) -> torch.Tensor:
            return policy.goal(preprocessor({c.goal_key: torch.as_tensor(raw, dtype=torch.float32)}))

        block = relabelled(block, np.stack(achieved), her_k, envs[0].unwrapped.compute_reward, normalised_goal,
                           np.random.default_rng(seeds[0]))
    return block


class ExploringActor(PolicyActor):
    """The induced policy's action (`by_bc`: pi_BC's) plus Gaussian noise of `fraction` x half the demonstrations'
    range of each action dim (`action_range`: normalised low and high), clipped to that range; drawn from `seed`, so
    a batch of the same seeds gives the same episodes."""

    def __init__(self, policy, preprocessor, postprocessor, fraction: float,
                 action_range: tuple[torch.Tensor, torch.Tensor] | None, seed: int, by_bc: bool = False):
        super().__init__(policy, preprocessor, postprocessor)
        self.fraction, self.action_range, self.by_bc = fraction, action_range, by_bc
        self.generator = torch.Generator().manual_seed(seed)

    def choose(self, task, envs: list, observations: list, batch: dict) -> torch.Tensor:
        p = self.policy
        action = p.bc(p.state(batch), p.goal(batch)) if self.by_bc else super().choose(task, envs, observations, batch)
        if self.fraction == 0:
            return action
        low, high = self.action_range
        noisy = action + self.fraction * (high - low) / 2 * torch.randn(action.shape, generator=self.generator)
        return torch.minimum(torch.maximum(noisy, low), high)


def relabelled(block: dict[str, torch.Tensor], achieved: np.ndarray, k: int, compute_reward, normalise_goal,
               rng: np.random.Generator) -> dict[str, torch.Tensor]:
    """HER's "future" relabelling of one batch of episodes: `block`'s rows are step-major (t * n_envs + episode),
    `achieved` the raw achieved goal after each step, (T, n_envs, 3). Every transition gets k copies, each with
    the goal g' = the achieved goal after a step t' >= t of its episode and the env's reward for it (0 where s'
    already achieves g', else -1), never marked for imitation."""
    steps, n = achieved.shape[:2]
    t, episode = np.repeat(np.arange(steps), n), np.tile(np.arange(n), steps)
    copies = []
    for _ in range(k):
        goal = achieved[rng.integers(t, steps), episode]
        reward = compute_reward(achieved[t, episode], goal, {})
        copies.append({**block, "g": normalise_goal(goal), "r": torch.as_tensor(reward, dtype=torch.float32),
                       "imitate": torch.zeros(len(t), dtype=torch.bool)})
    return {key: torch.cat([block[key], *(c[key] for c in copies)]) for key in block}


def evaluate_now(policy, preprocessor, postprocessor, task, seeds: list[int], envs) -> dict:
    """A curve point: the rates on the evaluation seeds, and each episode's outcome (`episodes`, for differences
    paired by episode)."""
    from vins_lerobot.eval.rollout import episode_outcomes, run_episodes

    records = run_episodes(PolicyActor(policy, preprocessor, postprocessor), task, seeds, envs=envs)
    return {"success_rate": float(np.mean([r.success for r in records])),
            "final_success_rate": float(np.mean([r.final_success for r in records])),
            "mean_return": float(np.mean([r.episode_return for r in records])), "episodes": episode_outcomes(records)}


def write_curve(output_dir: Path, curve: list[dict], title: str) -> None:
    """learning_curve.csv and .png, rewritten whole from the curve (so a resumed run repeats no row)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    csv_path, png_path = output_dir / "learning_curve.csv", output_dir / "learning_curve.png"
    write_csv(csv_path, [{k: v for k, v in row.items() if k != "episodes"} for row in curve])
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot([r["env_steps"] for r in curve], [100 * r["success_rate"] for r in curve], marker="o")
    ax.set_xlabel("env steps")
    ax.set_ylabel("success % (any step)")
    ax.set_ylim(0, 100)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, png_path)


def save(output_dir: Path, env_steps: int, policy, preprocessor, postprocessor, optimizer,
         buffer: ReplayBuffer, curve: list[dict], train_config: Path | None, options: dict) -> Path:
    """checkpoints/<env steps>/ in LeRobot's layout, written beside and renamed into place; then `last`.
    Only the newest checkpoint keeps the replay buffer (tens of MB): resuming needs no other."""
    from lerobot.utils.train_utils import save_training_state, update_last_checkpoint

    final = output_dir / "checkpoints" / f"{env_steps:07d}"  # fixed width: the same names when resumed with another total
    previous = (output_dir / "checkpoints" / "last").resolve() if (output_dir / "checkpoints" / "last").exists() else None
    with writing_folder(final) as partial:
        pretrained = partial / "pretrained_model"
        policy.save_pretrained(pretrained)
        preprocessor.save_pretrained(pretrained)
        postprocessor.save_pretrained(pretrained)
        if train_config is not None:  # evaluate.py reads the demos' seeds from it
            shutil.copy(train_config, pretrained / "train_config.json")
        save_training_state(partial, env_steps, optimizer)
        buffer.save(partial / "training_state" / BUFFER_FILE)
        (partial / "training_state" / CURVE_FILE).write_text(json.dumps(curve))
        (partial / "training_state" / OPTIONS_FILE).write_text(json.dumps(options))
    update_last_checkpoint(final)
    if previous is not None and previous != final.resolve():
        (previous / "training_state" / BUFFER_FILE).unlink(missing_ok=True)
    return final


def run_summary(result: dict, output_dir: Path, updates: str = "updates", digits: int = 0) -> str:
    """What a finished RL run prints: success at its start and end, this run's rates, and where its files are."""
    curve = result["curve"]
    collect = result["env_steps_this_run"] / max(result["collect_seconds"], 1e-9)
    update = result["updates_this_run"] / max(result["update_seconds"], 1e-9)
    return (f"success {curve[0]['success_rate']:.1%} at 0 env steps -> {curve[-1]['success_rate']:.1%} at"
            f" {curve[-1]['env_steps']}; this run: {collect:.0f} env steps/s collecting, {update:.{digits}f} {updates}/s\n"
            f"learning curve: {output_dir / 'learning_curve.csv'} and .png\n"
            f"checkpoint: {output_dir / 'checkpoints/last/pretrained_model'}")


def resume_state(last: Path, optimizer, capacity: int, log, done=lambda step: step) -> tuple:
    """What a run's newest checkpoint holds besides the policy: the env steps done, the optimizer (and the RNG
    states), the replay buffer with room for the rows to come (`capacity` in all, `done(step)` of them stored), the
    curve."""
    from lerobot.utils.train_utils import load_training_state

    step, optimizer, _ = load_training_state(last, optimizer, None)  # restores the RNG states too
    buffer = ReplayBuffer.load(last / "training_state" / BUFFER_FILE, extra_capacity=max(capacity - done(step), 0))
    curve = json.loads((last / "training_state" / CURVE_FILE).read_text())
    log(f"resuming from {last.resolve().name}: {step} env steps done, {buffer.size} transitions in the buffer")
    return step, optimizer, buffer, curve


def episode_seeds(root: Path, task, eval_episodes: int, env_steps: int, seed: int) -> tuple[list[int], list[int]]:
    """The evaluation seeds (the evaluator's, every RL method's) and the seeds of the episodes to collect: both
    disjoint from the demonstrations' and from each other."""
    from vins_lerobot.data.demos import dataset_seeds
    from vins_lerobot.seeds import evaluation_seeds

    exclude = dataset_seeds(root)
    eval_seeds = evaluation_seeds(eval_episodes, exclude)
    n_episodes = math.ceil(env_steps / task.episode_steps)
    return eval_seeds, evaluation_seeds(n_episodes, exclude | set(eval_seeds), stream=RL_SEED_STREAM + seed)


def make_optimizer(policy, train_bc: bool = False, train_value: bool = True):
    """Adam on V and M at the checkpoint's learning rates (on M alone without train_value); with train_bc, on pi_BC
    too (at its lr)."""
    c = policy.config
    groups = [{"params": list(policy.model.parameters()), "lr": c.model_lr}]
    if train_value:
        groups.insert(0, {"params": list(policy.value.parameters()), "lr": c.value_lr})
    if train_bc:
        groups.append({"params": list(policy.bc.parameters()), "lr": c.lr})
    return torch.optim.Adam(groups)


def start_overrides(cfg: RLConfig) -> dict:
    """The offline checkpoint's config fields the agent acts with: Algorithm 3 acts by the search whatever VINS chose
    (with --search checkpoint, as VINS chose), around a = 0 with alpha 1 unless around BC."""
    overrides = {"use_bc_prior": cfg.around_bc, **({"search": "on"} if cfg.search == "on" else {})}
    if cfg.alpha is not None or not cfg.around_bc:
        overrides["alpha"] = 1.0 if cfg.alpha is None else cfg.alpha
    if cfg.gamma is not None:
        overrides["gamma"] = cfg.gamma
    return overrides


def train_rl(cfg: RLConfig, progress: bool = True, log=print) -> dict:
    """Run (or resume) VINS+RL into cfg.output_dir; returns the learning curve and throughput."""
    from lerobot.datasets.utils import load_info
    from tqdm import tqdm

    from vins_lerobot.checkpoints import load_policy

    torch.set_num_threads(1)
    task, root = validate(cfg)
    output_dir = Path(cfg.output_dir)
    last = output_dir / "checkpoints" / "last"
    resuming = last.is_dir()
    train_config = Path(cfg.policy_path) / "train_config.json"
    if resuming:
        policy, pre, post = load_policy(last / "pretrained_model")
    else:
        policy, pre, post = load_policy(cfg.policy_path, start_overrides(cfg))
        torch.manual_seed(cfg.seed)
    optimizer = make_optimizer(policy, train_bc=cfg.bc_on_successes or cfg.bc_on_demos, train_value=not cfg.freeze_value)
    if cfg.freeze_value:
        policy.value.requires_grad_(False)  # L_vm's gradient reaches M through V, and V's own weights need none
    demos = demo_transitions(policy, pre, root)  # the buffer's first frames, V's anchors and the action range
    if resuming:
        step, optimizer, buffer, curve = resume_state(last, optimizer, cfg.env_steps * (1 + cfg.her_k), log,
                                                      done=lambda step: step * (1 + cfg.her_k))
    else:
        step, curve = 0, []
        buffer = ReplayBuffer(len(demos["s"]) + cfg.env_steps * (1 + cfg.her_k), demos["s"].shape[1], demos["g"].shape[1],
                              demos["a"].shape[1])
        buffer.add(**demos)
    demo_returns = demos["mc_return"] if cfg.ns_anchor == "mc_return" or cfg.mc_mu > 0 else None
    action_range = action_range_of(demos) if cfg.explore_std > 0 else None
    by_bc = cfg.collect_with == "bc"
    model_dims = policy.value.state_indices if cfg.model_loss_dims == "value" else None
    v_min = -1.0 / (1.0 - policy.config.gamma) if cfg.clip_targets else None  # returns of r in [-1, 0]
    policy.train()
    n_demo_frames = load_info(root)["total_frames"]  # the buffer starts with them
    eval_seeds, collect_seeds = episode_seeds(root, task, cfg.eval_episodes, cfg.env_steps, cfg.seed)
    envs = [make_env(task) for _ in range(cfg.n_envs)]
    options = resume_options(cfg, task)
    title = f"VINS+RL on {task.env_id} (search around {'BC' if cfg.around_bc else 'a = 0'})"
    collect_s = update_s = 0.0
    updates = run_steps = run_updates = 0
    try:
        if not curve:  # the starting point: the offline VINS policy under the RL search
            curve.append({"env_steps": 0, **evaluate_now(policy, pre, post, task, eval_seeds, envs), "updates": 0})
            save(output_dir, 0, policy, pre, post, optimizer, buffer, curve, train_config, options)
            write_curve(output_dir, curve, title)
            log(f"env steps 0: success {curve[-1]['success_rate']:.1%}")
        bar = tqdm(total=cfg.env_steps, initial=step, unit="env step", desc="VINS+RL", disable=not progress,
                   dynamic_ncols=True)
        on_demos = cfg.ns_mu > 0 or cfg.mc_mu > 0  # V's terms on the demonstration states
        while step < cfg.env_steps:
            start = time.perf_counter()
            for i in range(0, cfg.n_collect, cfg.n_envs * task.episode_steps):
                first = (step + i) // task.episode_steps
                buffer.add(**collect(policy, pre, post, task, envs, collect_seeds[first:first + cfg.n_envs],
                                     cfg.bootstrap_time_limit, cfg.her_k, cfg.explore_std, action_range, by_bc))
            collect_s += time.perf_counter() - start
            start = time.perf_counter()
            imitate = (buffer.imitation_indices() if cfg.bc_on_successes
                       else torch.arange(n_demo_frames) if cfg.bc_on_demos else None)
            for _ in range(cfg.n_inner):
                demo_batch = buffer.sample(cfg.batch_size, end=n_demo_frames) if on_demos else None
                if demo_returns is not None:
                    demo_batch["mc_return"] = demo_returns[demo_batch["index"]]
                    if cfg.ns_anchor == "mc_return":
                        demo_batch["ns_anchor"] = demo_batch["mc_return"]
                bc_batch = buffer.sample(cfg.batch_size, among=imitate) if imitate is not None else None
                logs = rl_update(policy, optimizer, buffer.sample(cfg.batch_size), demo_batch, cfg.ns_mu, v_min,
                                 bc_batch, cfg.mc_mu, train_value=not cfg.freeze_value,
                                 model_value_mu=cfg.model_value_mu, model_dims=model_dims)
            update_s += time.perf_counter() - start
            updates += cfg.n_inner
            run_updates += cfg.n_inner
            run_steps += cfg.n_collect
            step += cfg.n_collect
            bar.update(cfg.n_collect)
            if step % cfg.eval_freq == 0 or step >= cfg.env_steps:
                row = {"env_steps": step, **evaluate_now(policy, pre, post, task, eval_seeds, envs),
                       "updates": curve[-1]["updates"] + updates}
                updates = 0
                curve.append(row)
                bar.set_postfix({"success": f"{row['success_rate']:.0%}", **{k: f"{v:.3g}" for k, v in logs.items()}})
                save(output_dir, step, policy, pre, post, optimizer, buffer, curve, train_config, options)
                write_curve(output_dir, curve, title)
        bar.close()
    finally:
        for env in envs:
            env.close()
    return {"curve": curve, "output_dir": output_dir, "env_steps_this_run": run_steps, "updates_this_run": run_updates,
            "collect_seconds": collect_s, "update_seconds": update_s,
            "config": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(cfg).items()}}
