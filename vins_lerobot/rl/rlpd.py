"""An RLPD-style peer (Ball, Smith, Kostrikov, Levine 2023) on LeRobot's own SAC policy, on the demonstrations and
env steps VINS+RL gets.

Every critic update draws half its minibatch from the demonstrations and half from the agent's own transitions
(RLPD's symmetric sampling, as LeRobot's learner does with an offline dataset). The critics are an ensemble of
`num_critics` MLPs with LayerNorm whose TD target takes the min over a random `num_subsample_critics` of them. An
update step is LeRobot's learner's: `utd_ratio` critic updates, then one of the actor and of the temperature.
LeRobot's own actor and learner (lerobot/rl) drive only gym_hil and real robots, over gRPC; here the evaluator's
rollout loop steps the env and the losses are the policy's own (`SACPolicy.forward(batch, model=...)`).
Observations are normalised with the dataset's stats by SAC's own processor. Checkpoints use LeRobot's layout, as
VINS+RL's do, and a killed run resumes from the last one.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from vins_lerobot.data.features import ACTION, OBS_STATE
from vins_lerobot.data.features import OBS_GOAL as OBS_ENV_STATE  # LeRobot's environment_state: goal and objects
from vins_lerobot.envs.tasks import get_task, make_env
from vins_lerobot.rl.buffer import ReplayBuffer
from vins_lerobot.rl.vins_rl import (
    RLError,
    episode_seeds,
    evaluate_now,
    refuse_other_options,
    resume_state,
    save,
    write_curve,
)

# What a resumed run must share with the run it continues (--env_steps may grow).
RESUME_OPTIONS = ("task", "eval_freq", "eval_episodes", "seed", "num_critics", "num_subsample_critics", "utd_ratio",
                  "update_every", "batch_size", "learning_starts", "discount", "n_envs")


@dataclass
class RLPDConfig:
    dataset_root: Path  # the demonstrations: the offline half of every minibatch
    output_dir: Path
    task: str | None = None  # default: the dataset's env
    env_steps: int = 100_000
    eval_freq: int = 5000  # env steps between evaluations (and checkpoints)
    eval_episodes: int = 50
    seed: int = 0
    num_critics: int = 10  # RLPD's ensemble
    num_subsample_critics: int = 2  # the TD target's min is over this many, drawn afresh each update
    utd_ratio: int = 1  # critic updates per update step
    update_every: int = 2  # env steps per update step: 0.5 update steps an env step, VINS+RL's and SAC + HER's rate
    batch_size: int = 256  # per critic update; half demonstrations, half the agent's own transitions
    learning_starts: int = 1000  # env steps of uniform random actions before the first update (RLPD's start_training)
    discount: float = 0.98
    n_envs: int = 1  # episodes collected in lockstep


def validate(cfg: RLPDConfig):
    """Every check that needs no rollout; returns the task and the demonstrations' root."""
    from vins_lerobot.data.check import IncompleteDatasetError, dataset_env_id, require_complete_dataset

    for name in ("env_steps", "eval_freq", "eval_episodes", "num_critics", "num_subsample_critics", "utd_ratio",
                 "update_every", "batch_size", "n_envs"):
        if getattr(cfg, name) <= 0:
            flag = "eval.n_episodes" if name == "eval_episodes" else name
            raise RLError(f"--{flag} must be positive, got {getattr(cfg, name)}")
    if cfg.learning_starts < 0:
        raise RLError(f"--learning_starts must be >= 0, got {cfg.learning_starts}")
    if cfg.num_subsample_critics > cfg.num_critics:
        raise RLError(f"--num_subsample_critics ({cfg.num_subsample_critics}) must be at most --num_critics"
                      f" ({cfg.num_critics})")
    if cfg.batch_size % 2:
        raise RLError(f"--batch_size must be even (half demonstrations, half online), got {cfg.batch_size}")
    if not 0 <= cfg.discount < 1:
        raise RLError(f"--discount must be in [0, 1), got {cfg.discount}")
    try:
        root = require_complete_dataset(cfg.dataset_root)
        recorded = dataset_env_id(root)
        task = get_task(cfg.task or recorded or "")
    except (IncompleteDatasetError, ValueError) as e:
        raise RLError(str(e)) from None
    if recorded is not None and recorded != task.env_id:
        raise RLError(f"the demonstrations at {root} are of {recorded}, not {task.env_id}: pass their task (or none)"
                      " as --env, or demonstrations of this one")
    episode = cfg.n_envs * task.episode_steps
    if cfg.eval_freq % episode:
        raise RLError(f"--eval_freq must be a multiple of n_envs x {task.episode_steps} = {episode} (checkpoints fall"
                      f" between batches of whole episodes), got {cfg.eval_freq}")
    if cfg.env_steps % cfg.eval_freq:
        raise RLError(f"--env_steps must be a multiple of --eval_freq ({cfg.eval_freq}), got {cfg.env_steps}")
    refuse_other_options(Path(cfg.output_dir), resume_options(cfg, task), RLPDConfig)
    return task, root


def resume_options(cfg: RLPDConfig, task) -> dict:
    return {**{k: getattr(cfg, k) for k in RESUME_OPTIONS}, "task": task.name}


def sac_policy(cfg: RLPDConfig, root: Path):
    """LeRobot's SAC with RLPD's critics, on the dataset's state features, and its processors on the dataset's
    stats. Built directly: lerobot 0.4.4's make_policy passes `dataset_stats`, which SACPolicy does not take."""
    from lerobot.configs.types import NormalizationMode
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.datasets.utils import dataset_to_policy_features
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.policies.sac.configuration_sac import SACConfig
    from lerobot.policies.sac.modeling_sac import SACPolicy

    meta = LeRobotDatasetMetadata(f"local/{Path(root).name}", root=root)
    features = dataset_to_policy_features(meta.features)
    config = SACConfig(num_critics=cfg.num_critics, num_subsample_critics=cfg.num_subsample_critics,
                       utd_ratio=cfg.utd_ratio, discount=cfg.discount, device="cpu", use_torch_compile=False)
    # Actions stay in the env's [-1, 1] box, where SAC's tanh puts them (MIN_MAX would shrink it to the demos' range).
    config.normalization_mapping = {**config.normalization_mapping, "ACTION": NormalizationMode.IDENTITY}
    config.input_features = {k: features[k] for k in (OBS_STATE, OBS_ENV_STATE) if k in features}
    config.output_features = {ACTION: features[ACTION]}
    policy = SACPolicy(config)
    pre, post = make_pre_post_processors(config, dataset_stats=meta.stats)
    return policy, pre, post


def make_optimizers(policy) -> dict[str, torch.optim.Optimizer]:
    """LeRobot's learner's optimizers (lerobot/rl/learner.py, which imports grpc and so cannot be imported here)."""
    c = policy.config
    return {"actor": torch.optim.Adam([p for n, p in policy.actor.named_parameters()
                                       if not c.shared_encoder or not n.startswith("encoder")], lr=c.actor_lr),
            "critic": torch.optim.Adam(policy.critic_ensemble.parameters(), lr=c.critic_lr),
            "temperature": torch.optim.Adam([policy.log_alpha], lr=c.critic_lr)}


class Acting:
    """SAC as the rollout loop calls it: a sample of its actor while it learns, uniform in [-1, 1] before the
    first update, and at evaluation its deterministic action (the squashed mean)."""

    def __init__(self, policy, mode: str, generator: torch.Generator | None = None):
        self.policy, self.mode, self.generator = policy, mode, generator

    def reset(self) -> None:
        pass

    def select_action(self, batch: dict) -> torch.Tensor:
        if self.mode == "random":
            n, dim = len(batch[OBS_STATE]), self.policy.config.output_features[ACTION].shape[0]
            return torch.rand(n, dim, generator=self.generator) * 2 - 1
        actions, _, means = self.policy.actor(batch)
        return torch.tanh(means) if self.mode == "mean" else actions


def observation(batch: dict, policy) -> torch.Tensor:
    """The policy's preprocessed state features, concatenated: one buffer row (the buffer's goal stays empty)."""
    return torch.cat([batch[k] for k in policy.config.input_features], dim=-1)


def as_features(x: torch.Tensor, policy) -> dict[str, torch.Tensor]:
    """A buffer row split back into the policy's state features."""
    out, start = {}, 0
    for key, feature in policy.config.input_features.items():
        out[key] = x[:, start:start + feature.shape[0]]
        start += feature.shape[0]
    return out


def demo_transitions(policy, pre, root: Path) -> dict[str, torch.Tensor]:
    """The demonstrations' transitions with a next frame, normalised by SAC's processor; r = -1 a step until
    success, as VINS+RL's; no demonstration frame is terminal (their episodes end at the time limit)."""
    from vins_lerobot.policies.transitions import DatasetTransitions

    first, *rest = policy.config.input_features  # the buffer row's order: observation(batch, policy)'s
    demos = DatasetTransitions(root, [first], rest[0] if rest else None, pre, gamma=1.0)
    rows = demos.real_next.nonzero().squeeze(-1)
    s = torch.cat([demos.state, demos.goal], dim=-1)
    action = demos.executed_action if demos.executed_action is not None else demos.action
    return {"s": s[rows], "s_next": s[demos.next_row[rows]], "g": torch.zeros(len(rows), 0), "a": action[rows],
            "r": demos.reward[rows], "terminal": torch.zeros(len(rows), dtype=torch.bool)}


def minibatch(policy, online: ReplayBuffer, offline: ReplayBuffer, size: int) -> dict:
    """Half the demonstrations', half the agent's: SACPolicy.forward's batch."""
    a, b = online.sample(size // 2), offline.sample(size // 2)
    cat = {k: torch.cat([a[k], b[k]]) for k in ("s", "s_next", "a", "r", "terminal")}
    return {ACTION: cat["a"], "reward": cat["r"], "done": cat["terminal"].float(),
            "state": as_features(cat["s"], policy), "next_state": as_features(cat["s_next"], policy)}


def _step(optimizer, loss, parameters, clip: float) -> None:
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(parameters, max_norm=clip)
    optimizer.step()


def update_step(policy, optimizers, online: ReplayBuffer, offline: ReplayBuffer, batch_size: int) -> dict[str, float]:
    """LeRobot's learner's optimization step: utd_ratio critic updates (each followed by the target update but the
    last), then the actor's and the temperature's on the last minibatch, then the target update."""
    c = policy.config
    with torch.enable_grad():  # the rollout loop runs under no_grad
        for i in range(c.utd_ratio):
            batch = minibatch(policy, online, offline, batch_size)
            l_critic = policy.forward(batch, model="critic")["loss_critic"]
            _step(optimizers["critic"], l_critic, policy.critic_ensemble.parameters(), c.grad_clip_norm)
            if i < c.utd_ratio - 1:
                policy.update_target_networks()
        l_actor = policy.forward(batch, model="actor")["loss_actor"]
        _step(optimizers["actor"], l_actor, policy.actor.parameters(), c.grad_clip_norm)
        l_temperature = policy.forward(batch, model="temperature")["loss_temperature"]
        _step(optimizers["temperature"], l_temperature, [policy.log_alpha], c.grad_clip_norm)
    policy.update_target_networks()
    return {"critic_loss": l_critic.item(), "actor_loss": l_actor.item(), "temperature": policy.temperature}


def train_rlpd(cfg: RLPDConfig, log=print) -> dict:
    """Run (or resume) the RLPD-style peer into cfg.output_dir; returns its learning curve and throughput."""
    from vins_lerobot.data.features import observation_batch
    from vins_lerobot.eval.rollout import PolicyActor, run_episodes

    torch.set_num_threads(1)
    task, root = validate(cfg)
    output_dir = Path(cfg.output_dir)
    last = output_dir / "checkpoints" / "last"
    options = resume_options(cfg, task)
    torch.manual_seed(cfg.seed)
    policy, pre, post = sac_policy(cfg, root)
    optimizers = make_optimizers(policy)
    demos = demo_transitions(policy, pre, root)
    offline = ReplayBuffer(len(demos["s"]), demos["s"].shape[1], 0, demos["a"].shape[1])
    offline.add(**demos)
    if last.is_dir():
        from safetensors.torch import load_model

        load_model(policy, str(last / "pretrained_model" / "model.safetensors"))  # the encoders are shared tensors
        step, optimizers, online, curve = resume_state(last, optimizers, cfg.env_steps, log)
    else:
        step, curve = 0, []
        online = ReplayBuffer(cfg.env_steps, demos["s"].shape[1], 0, demos["a"].shape[1])
    eval_seeds, collect_seeds = episode_seeds(root, task, cfg.eval_episodes, cfg.env_steps, cfg.seed)
    envs = [make_env(task) for _ in range(cfg.n_envs)]
    title = f"RLPD-style SAC on {task.env_id}"
    seconds = {"collect": 0.0, "update": 0.0}
    counts = {"env_steps": 0, "updates": 0, "since_row": 0}
    logs: dict[str, float] = {}

    def record(t: int, batch: dict, action: torch.Tensor, steps: list) -> None:
        nonlocal step, logs
        next_batch = pre(observation_batch(task, [s[0] for s in steps]))
        online.add(s=observation(batch, policy), s_next=observation(next_batch, policy),
                   g=torch.zeros(len(steps), 0), a=action,
                   r=torch.tensor([float(task.success(s[4])) - 1.0 for s in steps]),
                   terminal=torch.tensor([bool(s[2]) for s in steps]))  # a time limit is a cut, not an end
        before, step = step, step + len(steps)
        counts["env_steps"] += len(steps)
        due = step // cfg.update_every - before // cfg.update_every
        if step >= cfg.learning_starts and due:
            start = time.perf_counter()
            for _ in range(due):
                logs = update_step(policy, optimizers, online, offline, cfg.batch_size)
            seconds["update"] += time.perf_counter() - start
            counts["updates"] += due
            counts["since_row"] += due

    try:
        if not curve:
            curve.append({"env_steps": 0, **evaluate_now(Acting(policy, "mean"), pre, post, task, eval_seeds, envs),
                          "updates": 0})
            save(output_dir, 0, policy, pre, post, optimizers, online, curve, None, options)
            write_curve(output_dir, curve, title)
        while step < cfg.env_steps:
            start, updating = time.perf_counter(), seconds["update"]
            first = step // task.episode_steps
            mode = "random" if step < cfg.learning_starts else "sample"
            generator = torch.Generator().manual_seed(collect_seeds[first])  # the same random actions when resumed
            run_episodes(PolicyActor(Acting(policy, mode, generator), pre, post), task,
                         collect_seeds[first:first + cfg.n_envs], envs=envs, on_step=record)
            seconds["collect"] += time.perf_counter() - start - (seconds["update"] - updating)
            if step % cfg.eval_freq == 0:
                row = {"env_steps": step, **evaluate_now(Acting(policy, "mean"), pre, post, task, eval_seeds, envs),
                       "updates": curve[-1]["updates"] + counts["since_row"]}
                counts["since_row"] = 0
                curve.append(row)
                log(f"env steps {step}: success {row['success_rate']:.1%}, held {row['final_success_rate']:.1%}"
                    + "".join(f", {k} {v:.3g}" for k, v in logs.items()))
                save(output_dir, step, policy, pre, post, optimizers, online, curve, None, options)
                write_curve(output_dir, curve, title)
    finally:
        for env in envs:
            env.close()
    return {"curve": curve, "output_dir": output_dir, "env_steps_this_run": counts["env_steps"],
            "updates_this_run": counts["updates"], "collect_seconds": seconds["collect"],
            "update_seconds": seconds["update"],
            "config": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(cfg).items()}}
