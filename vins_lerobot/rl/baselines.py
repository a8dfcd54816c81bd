"""RL baselines from stable-baselines3 on the same tasks and evaluation: SAC with HER (a) from scratch and
(b) with the demonstrations preloaded in its replay buffer and the actor pre-trained by BC (close in
spirit to Nair et al. 2018, the paper's main baseline)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from vins_lerobot.data.features import ACTION, OBS_ACHIEVED_GOAL, OBS_GOAL, OBS_STATE
from vins_lerobot.envs.fetch import FetchTask, make_env
from vins_lerobot.signed import check_signed, sign

BASELINES = ("sac_her", "sac_her_demos")


@dataclass
class BaselineConfig:
    kind: str  # one of BASELINES
    env_steps: int = 100_000
    eval_freq: int = 5000
    eval_episodes: int = 50
    seed: int = 0
    bc_steps: int = 2000  # actor pre-training steps (sac_her_demos)
    learning_starts: int = 1000
    train_freq: int = 100  # env steps between update phases: 2 episodes, as in the HER paper's Fetch setup
    gradient_steps: int = 50  # 0.5 updates per env step, HER's ratio and VINS+RL's (500 per 1000)


def make_agent(task: FetchTask, cfg: BaselineConfig):
    """SAC + HER ('future', 4 sampled goals) with the usual Fetch settings of the RL zoo."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.her import HerReplayBuffer

    torch.set_num_threads(1)
    model = SAC("MultiInputPolicy", make_env(task), replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
                learning_starts=cfg.learning_starts, train_freq=cfg.train_freq, gradient_steps=cfg.gradient_steps,
                batch_size=256, gamma=0.95, tau=0.05, learning_rate=1e-3,
                buffer_size=cfg.env_steps + 100_000, policy_kwargs={"net_arch": [256, 256, 256]},
                seed=cfg.seed, device="cpu", verbose=0)
    # SB3's default logger makes an empty /tmp/SB3-<time> folder on every learn() call; ours writes nowhere
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def demo_episodes(root: Path):
    """Each episode's observation dicts and actions, from a make_demos dataset."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vins_lerobot.data.check import require_complete_dataset

    ds = LeRobotDataset(f"local/{Path(root).name}", root=require_complete_dataset(root))
    table = ds.hf_dataset.with_format("numpy")[:]
    episodes = table["episode_index"]
    for e in np.unique(episodes):
        rows = np.nonzero(episodes == e)[0]
        yield ({"observation": table[OBS_STATE][rows], "achieved_goal": table[OBS_ACHIEVED_GOAL][rows],
                "desired_goal": table[OBS_GOAL][rows]}, table[ACTION][rows])


def preload_demos(model, root: Path, task: FetchTask) -> int:
    """Add the demonstrations to the HER buffer as whole episodes (the last frame has no successor, so each
    episode gives len - 1 transitions, the last marked as a time-limit end); returns the count."""
    env = model.get_env().envs[0].unwrapped
    n = 0
    for obs, actions in demo_episodes(root):
        length = len(actions)
        for t in range(length - 1):
            o = {k: v[t:t + 1] for k, v in obs.items()}
            o_next = {k: v[t + 1:t + 2] for k, v in obs.items()}
            reward = env.compute_reward(o_next["achieved_goal"], o_next["desired_goal"], {})
            last = t == length - 2
            model.replay_buffer.add(o, o_next, actions[t:t + 1], np.asarray(reward, dtype=np.float32).reshape(1),
                                    np.array([last]), [{"TimeLimit.truncated": last}])
            n += 1
    return n


def bc_pretrain(model, root: Path, steps: int, batch_size: int = 256) -> float:
    """Pre-train SAC's actor (its deterministic action) on the demonstrations by MSE; returns the last loss."""
    obs_list, act_list = zip(*demo_episodes(root), strict=True)
    obs = {k: np.concatenate([o[k] for o in obs_list]) for k in obs_list[0]}
    actions = torch.as_tensor(np.concatenate(act_list))
    obs_t, _ = model.policy.obs_to_tensor(obs)
    gen = torch.Generator().manual_seed(0)
    loss = torch.tensor(0.0)
    for _ in range(steps):
        idx = torch.randint(len(actions), (batch_size,), generator=gen)
        pred = model.actor({k: v[idx] for k, v in obs_t.items()}, deterministic=True)
        loss = torch.mean((pred - actions[idx]) ** 2)
        model.actor.optimizer.zero_grad()
        loss.backward()
        model.actor.optimizer.step()
    return float(loss.detach())


def evaluate_agent(model, task: FetchTask, seeds: list[int]) -> dict:
    """Deterministic actions on the evaluation seeds; success = the goal reached at any step."""
    env = make_env(task)
    success, final, returns = [], [], []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        done, ret, hit, info = False, 0.0, False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            ret += reward
            hit = hit or bool(info["is_success"])
            done = terminated or truncated
        success.append(hit)
        final.append(bool(info["is_success"]))
        returns.append(ret)
    env.close()
    return {"success_rate": float(np.mean(success)), "final_success_rate": float(np.mean(final)),
            "mean_return": float(np.mean(returns))}


CHECKPOINT = "checkpoint"  # run_dir/checkpoint/: the agent, its replay buffer and the curve, replaced whole
PICKLED = ["model.zip", "replay_buffer.pkl"]  # what SB3 unpickles: signed (HMAC-SHA256) when written, checked before read


def save_checkpoint(model, curve: list[dict], run_dir: Path) -> None:
    """The agent (weights, optimizers, step count), its replay buffer and the curve so far, as one folder."""
    import json

    from vins_lerobot.atomic import writing_folder

    with writing_folder(Path(run_dir) / CHECKPOINT) as partial:
        partial.mkdir(parents=True)
        model.save(partial / "model.zip")
        model.save_replay_buffer(partial / "replay_buffer.pkl")
        sign(partial, PICKLED)  # SB3 reads both back by unpickling: only this machine's own are read
        (partial / "curve.json").write_text(json.dumps(curve))


def load_checkpoint(task: FetchTask, cfg: BaselineConfig, run_dir: Path):
    """The agent and curve a killed run left in run_dir, or (None, None)."""
    import json

    folder = Path(run_dir) / CHECKPOINT
    if not (folder / "curve.json").is_file():
        return None, None
    from stable_baselines3.common.save_util import load_from_zip_file

    check_signed(folder, PICKLED)  # before SB3 unpickles anything of it
    model = make_agent(task, cfg)  # the same settings and env (SAC.load cannot rebuild HER's buffer without one)
    data, params, variables = load_from_zip_file(folder / "model.zip", device="cpu")
    model.set_parameters(params, exact_match=True)  # the networks and their optimizers
    for name, value in variables.items():  # log_ent_coef, the entropy temperature
        getattr(model, name).data.copy_(value.data)
    model.num_timesteps, model._n_updates = data["num_timesteps"], data["_n_updates"]
    model.load_replay_buffer(folder / "replay_buffer.pkl")  # HER's is given the env back
    return model, json.loads((folder / "curve.json").read_text())


def run_baseline(cfg: BaselineConfig, task: FetchTask, dataset_root: Path, eval_seeds: list[int],
                 run_dir: Path | None = None) -> dict:
    """Train one baseline, evaluating every eval_freq env steps; returns its learning curve. With run_dir, a
    checkpoint is kept at every evaluation and a killed run resumes from the last one (its curve goes on from
    there; SB3's env and RNG states are not kept, so the resumed steps are not the uninterrupted run's)."""
    if cfg.kind not in BASELINES:
        raise ValueError(f"unknown baseline {cfg.kind!r}; one of {BASELINES}")
    model, curve = load_checkpoint(task, cfg, run_dir) if run_dir is not None else (None, None)
    if model is None:
        model = make_agent(task, cfg)
        if cfg.kind == "sac_her_demos":
            preload_demos(model, dataset_root, task)
            bc_pretrain(model, dataset_root, cfg.bc_steps)
        curve = [{"env_steps": 0, **evaluate_agent(model, task, eval_seeds)}]
    start = time.perf_counter()
    while curve[-1]["env_steps"] < cfg.env_steps:
        chunk = min(cfg.eval_freq, cfg.env_steps - curve[-1]["env_steps"])
        model.learn(total_timesteps=chunk, reset_num_timesteps=False, progress_bar=False)
        curve.append({"env_steps": curve[-1]["env_steps"] + chunk, **evaluate_agent(model, task, eval_seeds)})
        if run_dir is not None:
            save_checkpoint(model, curve, run_dir)
    return {"curve": curve, "train_seconds": time.perf_counter() - start}
