"""Validation during training (the stopping rule's learning curves), passed to the trainer by its caller when the
dataset's env is known: every `--eval_freq` steps, the current policy is rolled out on the validation seed stream
and, for vins, V is compared with the Monte-Carlo return on held-out expert episodes.

The held-out episodes are fresh rollouts of the dataset's own scripted expert (same task, same action noise)
on validation seeds, so no second dataset is needed and none of them was trained on. Evaluating leaves the
training RNG streams untouched: a run with a learning curve ends with the same weights as one without.
"""

from __future__ import annotations

import csv
import random
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.utils import load_info

from vins_lerobot.data.demos import PROVENANCE_KEY, dataset_seeds
from vins_lerobot.data.features import REWARD, SUCCESS, observation_features
from vins_lerobot.data.rollout import rollout
from vins_lerobot.envs.tasks import get_task, make_env
from vins_lerobot.eval.evaluate import BATCH_ENVS
from vins_lerobot.eval.rollout import PolicyActor, run_episodes
from vins_lerobot.experts import make_expert
from vins_lerobot.outputs import save_figure, write_csv
from vins_lerobot.policies.transitions import frame_rewards, return_to_go
from vins_lerobot.policies.vins.value_report import ValueReport, value_report
from vins_lerobot.seeds import VALIDATION_SEED_STREAM, evaluation_seeds

CURVE_CSV = "learning_curve.csv"
CURVE_PNG = "learning_curve.png"
# The least gain (mean of success at any step and held, as a fraction) by which the search must beat BC's own action on
# the validation episodes to be kept: a tie, or a win by noise alone, keeps BC's action.
SEARCH_MIN_GAIN = 0.025
HELDOUT_FRAMES = 1000  # V is checked on this many held-out expert frames: 20 Fetch episodes, 2 of Meta-World


def search_gain(on: np.ndarray, off: np.ndarray) -> tuple[float, float]:
    """The search's gain over BC's action on the same episodes (each episode's mean of success at any step and held
    at the end, search minus prior) and its one-sided 95% lower bound (normal, over the paired episodes)."""
    d = np.asarray(on, dtype=float) - np.asarray(off, dtype=float)
    mean = float(d.mean())
    if len(d) < 2:
        return mean, -np.inf
    return mean, mean - 1.645 * float(d.std(ddof=1)) / len(d) ** 0.5


def keeps_search(gain: float, lower: float) -> bool:
    """Validation keeps the search only where it is better than BC's action beyond the episodes' noise."""
    return lower > 1e-9 and gain >= SEARCH_MIN_GAIN - 1e-9


def heldout_expert_episodes(dataset_root: Path, n_episodes: int, exclude: set[int]) -> dict[str, torch.Tensor]:
    """Successful rollouts of the dataset's expert (its task and noise) on validation seeds: the raw observation
    features, reward and episode index of every frame."""
    record = load_info(Path(dataset_root)).get(PROVENANCE_KEY, {})
    task = get_task(record.get("env_id", ""))
    noise = float(record.get("config", {}).get("noise", 0.0))
    env, expert = make_env(task), make_expert(task)
    observation_keys = list(observation_features(task))
    columns: dict[str, list] = {k: [] for k in (*observation_keys, REWARD, SUCCESS, "episode_index")}
    # Seeds past the first 10,000 of the validation stream: the policy's own validation episodes use the first.
    seeds = evaluation_seeds(10_000 + 4 * n_episodes, exclude, VALIDATION_SEED_STREAM)[10_000:]
    try:
        for seed in seeds:
            episode = rollout(env, task, expert, seed, noise, np.random.default_rng([seed, 1]))
            if not episode.succeeded(task):
                continue  # the demonstrations keep successes only
            for key in (*observation_keys, REWARD, SUCCESS):
                columns[key].append(episode.frames[key])
            columns["episode_index"].append(np.full(episode.length, len(columns["episode_index"])))
            if len(columns["episode_index"]) == n_episodes:
                break
    finally:
        env.close()
    return {k: torch.as_tensor(np.concatenate(v)) for k, v in columns.items()}


class LearningCurve:
    """Rows of (step, validation success, V's bias against the return, the training losses)."""

    def __init__(self, output_dir: Path, dataset_root: Path, policy_cfg, preprocessor, n_episodes: int):
        self.path = Path(output_dir) / CURVE_CSV
        self.title = f"{policy_cfg.type} on {Path(dataset_root).name}"
        exclude = dataset_seeds(Path(dataset_root))
        self.task = get_task(load_info(Path(dataset_root)).get(PROVENANCE_KEY, {}).get("env_id", ""))
        self.seeds = evaluation_seeds(n_episodes, exclude, VALIDATION_SEED_STREAM)
        # The next n_episodes of the stream: a search that wins on self.seeds must win again on these to be kept.
        self.confirm_seeds = evaluation_seeds(2 * n_episodes, exclude, VALIDATION_SEED_STREAM)[n_episodes:]
        # Held-out expert episodes for V's bias: rolled out at the first evaluation, not at start-up.
        self._heldout_args = (dataset_root, exclude, policy_cfg, preprocessor) if policy_cfg.type == "vins" else None
        self._heldout = None
        self.rows: list[dict] = []
        self.seconds = 0.0  # wall time spent evaluating
        self._envs = None

    def resume(self, step: int) -> None:
        """Keep the rows of an interrupted run up to `step` (the checkpoint it resumes from)."""
        if self.path.is_file():
            self.rows = [r for r in read_curve(self.path) if r["step"] <= step]

    def value(self, policy) -> ValueReport | None:
        if self._heldout_args is None:
            return None
        if self._heldout is None:
            root, exclude, cfg, preprocessor = self._heldout_args
            raw = heldout_expert_episodes(root, max(2, HELDOUT_FRAMES // self.task.episode_steps), exclude)
            normalised = preprocessor({k: v for k, v in raw.items() if k in cfg.input_features})
            rewards = frame_rewards({k: raw[k].numpy() for k in (REWARD, SUCCESS, "episode_index")}, cfg.reward)
            self._heldout = (policy.state(normalised), policy.goal(normalised),
                             return_to_go(rewards, raw["episode_index"], cfg.gamma))
        return value_report(policy, *self._heldout)

    def record(self, step: int, policy, preprocessor, postprocessor, logs: dict) -> dict:
        """Evaluate the current policy (in eval mode, RNG streams restored after) and append a row."""
        start = time.perf_counter()
        states = (torch.get_rng_state(), np.random.get_state(), random.getstate())
        was_training = policy.training
        policy.eval()
        try:
            if self._envs is None:
                self._envs = [make_env(self.task) for _ in range(BATCH_ENVS)]
            if getattr(policy.config, "search", None) == "auto":
                row = {"step": step, **self.choose_search(step, policy, preprocessor, postprocessor)}
            else:
                row = {"step": step, **self.success(policy, preprocessor, postprocessor)}
            report = self.value(policy)
            if report is not None:
                row.update(value_mean=report.mean_v, value_bias=report.bias, value_min=report.min_v,
                           value_max=report.max_v)
            row.update({k: float(v) for k, v in logs.items()})
        finally:
            policy.train(was_training)
            torch.set_rng_state(states[0])
            np.random.set_state(states[1])
            random.setstate(states[2])
            self.seconds += time.perf_counter() - start
        self.rows = [r for r in self.rows if r["step"] < step] + [row]
        self.write()
        return row

    def success(self, policy, preprocessor, postprocessor, seeds: list[int] | None = None) -> dict:
        """The policy's success on the validation episodes (or `seeds`): at any step, and held at the last step."""
        return success_rates(self.outcomes(policy, preprocessor, postprocessor, seeds))

    def outcomes(self, policy, preprocessor, postprocessor, seeds: list[int] | None = None) -> list:
        """The policy's episode records on the validation seeds (or `seeds`), in their order."""
        return run_episodes(PolicyActor(policy, preprocessor, postprocessor), self.task,
                            self.seeds if seeds is None else seeds, envs=self._envs)

    def compare_search(self, policy, preprocessor, postprocessor, seeds: list[int]) -> tuple[dict, dict, float, float]:
        """The search's and BC's own action's success on the same episodes, the search's gain and its lower bound."""
        records = {}
        for searches in (True, False):
            policy.config.search_chosen = searches
            records[searches] = self.outcomes(policy, preprocessor, postprocessor, seeds)
        gain, lower = search_gain(episode_scores(records[True]), episode_scores(records[False]))
        return success_rates(records[True]), success_rates(records[False]), gain, lower

    def choose_search(self, step: int, policy, preprocessor, postprocessor) -> dict:
        """search=auto: roll out the search and BC's own action on the same validation episodes; keep the search only
        where its gain (`search_gain`) is above 0 with a one-sided 95% bound and at least SEARCH_MIN_GAIN, and again
        on as many fresh episodes (`confirm_seeds`): one set's win by chance, checked at every step of the stopping
        rule, would otherwise keep a search that loses. The row's success is the chosen one's on the first set."""
        on, off, gain, lower = self.compare_search(policy, preprocessor, postprocessor, self.seeds)
        chosen = keeps_search(gain, lower)
        reason = (f"validation at step {step} on {len(self.seeds)} episodes (any step / held at the end): the search"
                  f" {100 * on['success_rate']:.0f}% / {100 * on['final_success_rate']:.0f}%, BC's action"
                  f" {100 * off['success_rate']:.0f}% / {100 * off['final_success_rate']:.0f}%; the search's gain"
                  f" {100 * gain:+.1f} points, 95% lower bound {100 * lower:+.1f}")
        row = {}
        if chosen:
            *_, confirm_gain, confirm_lower = self.compare_search(policy, preprocessor, postprocessor,
                                                                  self.confirm_seeds)
            chosen = keeps_search(confirm_gain, confirm_lower)
            reason += (f"; on {len(self.confirm_seeds)} fresh episodes {100 * confirm_gain:+.1f} points, 95% lower"
                       f" bound {100 * confirm_lower:+.1f} ({'confirmed' if chosen else 'not confirmed'})")
            row = {"confirm_gain": confirm_gain, "confirm_gain_lower": confirm_lower}
        verdict = "the search" if chosen else "BC's action"
        policy.set_search_choice(chosen, f"{reason}: {verdict}")
        return {**(on if chosen else off), "search_chosen": float(chosen), "search_gain": gain,
                "search_gain_lower": lower, **row,
                "search_success_rate": on["success_rate"], "search_final_success_rate": on["final_success_rate"],
                "prior_success_rate": off["success_rate"], "prior_final_success_rate": off["final_success_rate"]}

    def close(self) -> None:
        for env in self._envs or []:
            env.close()
        self._envs = None

    def write(self) -> None:
        """learning_curve.csv and .png, each written beside and renamed into place."""
        write_csv(self.path, self.rows)
        plot_curves({self.title: self.rows}, self.path.with_name(CURVE_PNG))


def success_rates(records: list) -> dict:
    """Success at any step and held at the last step, as fractions of the episodes."""
    return {"success_rate": float(np.mean([r.success for r in records])),
            "final_success_rate": float(np.mean([r.final_success for r in records]))}


def episode_scores(records: list) -> np.ndarray:
    """Each episode's mean of success at any step and held at the end: the search's gain is measured on these."""
    return np.array([(r.success + r.final_success) / 2 for r in records], dtype=float)


def read_curve(path: Path) -> list[dict]:
    with Path(path).open() as f:
        return [{k: int(float(v)) if k == "step" else float(v) for k, v in r.items() if v != ""}
                for r in csv.DictReader(f)]


def plot_curves(curves: dict[str, list[dict]], out: Path, title: str | None = None) -> None:
    """Success (any step: solid; held at the last step: dashed) and V's bias against training steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_s, ax_v) = plt.subplots(1, 2, figsize=(11, 4))
    for i, (label, rows) in enumerate(curves.items()):
        colour = f"C{i % 10}"
        steps = [r["step"] for r in rows]
        ax_s.plot(steps, [100 * r["success_rate"] for r in rows], color=colour, marker="o", ms=3, label=label)
        ax_s.plot(steps, [100 * r["final_success_rate"] for r in rows], color=colour, ls="--", lw=1)
        biased = [r for r in rows if "value_bias" in r]
        if biased:
            ax_v.plot([r["step"] for r in biased], [r["value_bias"] for r in biased], color=colour, marker="o", ms=3,
                      label=label)
    ax_s.set(xlabel="training steps", ylabel="validation success % (solid: any step, dashed: at the end)",
             ylim=(0, 100))
    ax_v.set(xlabel="training steps", ylabel="V - return on held-out expert states (steps)")
    ax_v.axhline(0, color="k", lw=0.8)
    for ax in (ax_s, ax_v):
        ax.grid(alpha=0.3)
    if len(curves) > 1 or title is None:
        ax_s.legend(fontsize=7)
    fig.suptitle(title or next(iter(curves)))
    fig.tight_layout()
    save_figure(fig, out)


def dataset_validation(root: Path):
    """The validation `train()` takes for a dataset whose metadata names its env (make_demos wrote it), else None."""
    from vins_lerobot.data.check import dataset_env_id

    return LearningCurve if dataset_env_id(Path(root)) is not None else None
