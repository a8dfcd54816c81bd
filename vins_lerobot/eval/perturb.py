"""Perturbations mid-episode, for testing self-correction: the same disturbance for every method.

Two kinds, each with a magnitude in metres (0 = no perturbation, the unperturbed episode exactly):
- `gripper`: from `step` on, for `duration` steps, a push in a fixed horizontal direction is added to the
  policy's dx, dy (clipped to the action box), `magnitude` metres of mocap motion in all (the task's
  `action_metres` a unit): the gripper is driven off course (on Fetch it follows about 65% of a commanded move, so
  0.1 moves it about 6.5 cm; tests/eval/test_perturb.py).
- `object`: at `step`, the object is moved `magnitude` metres horizontally (kept on the table) and stopped:
  a pushed block is displaced, a grasped one is dropped. Each task family moves its own object
  (`task.displace_object`); a task whose object is fixed (a door, a drawer) has none to move.
The direction is drawn from the episode's seed alone, so every method meets the same perturbation.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from vins_lerobot.seeds import DIRECTION_SEED_STREAM

PERTURB_KINDS = ("gripper", "object")
DEFAULT_STEP = 10  # mid-course for Push (pushing) and Pick (grasping or carrying) with our experts
DEFAULT_DURATION = 5
TABLE_MARGIN = 0.03  # m: a displaced object stays this far inside the table's edge


@dataclass(frozen=True)
class Perturbation:
    kind: str
    magnitude: float  # m
    step: int = DEFAULT_STEP  # the env step it starts at: before the policy's action of that step
    duration: int = DEFAULT_DURATION  # gripper: the steps the push is spread over

    def check(self, task=None) -> None:
        """A ValueError naming the problem, before any episode runs (`task`: its episode length and object)."""
        if self.kind not in PERTURB_KINDS:
            raise ValueError(f"unknown perturbation kind {self.kind!r}; choose one of {', '.join(PERTURB_KINDS)}")
        if not math.isfinite(self.magnitude) or self.magnitude < 0:
            raise ValueError(f"the perturbation's magnitude must be a distance >= 0 in metres, got {self.magnitude}")
        if self.duration < 1:
            raise ValueError(f"the perturbation's duration must be >= 1 step, got {self.duration}")
        if task is None:
            return
        last = self.step + (self.duration if self.kind == "gripper" else 1)
        if self.step < 0 or last > task.episode_steps:
            raise ValueError(f"a {self.kind} perturbation at step {self.step} (for {last - self.step} step(s)) is"
                             f" outside the {task.episode_steps}-step episode; pick a step in"
                             f" 0..{task.episode_steps - (last - self.step)}")
        if self.kind == "object" and not task.movable_object:
            raise ValueError(f"{task.env_id} has no object to displace (none, or one fixed to its frame); use the"
                             " gripper perturbation")

    @property
    def active(self) -> bool:
        return self.magnitude > 0

    def label(self) -> str:
        return f"{self.kind} {self.magnitude:g} m at step {self.step}"

    def to_dict(self) -> dict:
        return asdict(self)


def parse_perturbation(text: str, step: int = DEFAULT_STEP, duration: int = DEFAULT_DURATION) -> Perturbation:
    """`KIND:METRES`, e.g. `gripper:0.1` or `object:0.05`."""
    kind, sep, magnitude = text.partition(":")
    try:
        value = float(magnitude)
    except ValueError:
        value = None
    if not sep or value is None:
        raise ValueError(f"expected --perturb KIND:METRES with KIND in {', '.join(PERTURB_KINDS)}, got {text!r}")
    perturbation = Perturbation(kind, value, step, duration)
    perturbation.check()
    return perturbation


def directions(seeds: list[int]) -> np.ndarray:
    """A horizontal unit vector per episode, a function of its seed only: (n, 2)."""
    angles = np.array([np.random.default_rng([DIRECTION_SEED_STREAM, s]).uniform(0, 2 * np.pi) for s in seeds])
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


def push_actions(p: Perturbation, t: int, actions: np.ndarray, dirs: np.ndarray, task) -> np.ndarray:
    """The actions of step t with the gripper push added (a copy; unchanged outside the push's steps)."""
    if p.kind != "gripper" or not p.active or not p.step <= t < p.step + p.duration:
        return actions
    pushed = actions.copy()
    pushed[:, :2] += dirs * p.magnitude / (p.duration * task.action_metres)
    return np.clip(pushed, -1.0, 1.0)


def displace_objects(p: Perturbation, t: int, envs: list, observations: list, dirs: np.ndarray, task) -> list:
    """At the object perturbation's step, move each env's object and return the observations it now gives."""
    if p.kind != "object" or not p.active or t != p.step:
        return observations
    return [task.displace_object(env, p.magnitude * d, TABLE_MARGIN) for env, d in zip(envs, dirs, strict=True)]
