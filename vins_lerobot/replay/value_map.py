"""Value maps: V over a grid of gripper x-y positions, the rest of the state held at the current one.

The paper's Figure 1 in our terms: with negative sampling V falls off away from the demonstrations;
without it, V extrapolates arbitrarily there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from vins_lerobot.data.features import OBS_GOAL, OBS_STATE
from vins_lerobot.envs.fetch import GRIP_POS, OBJECT_POS, OBJECT_REL_POS, FetchTask
from vins_lerobot.replay.recording import TABLE_CENTER, TABLE_HALF_SIZES

# The table top, where every Fetch goal and demonstration lies.
TABLE_X = (TABLE_CENTER[0] - TABLE_HALF_SIZES[0], TABLE_CENTER[0] + TABLE_HALF_SIZES[0])
TABLE_Y = (TABLE_CENTER[1] - TABLE_HALF_SIZES[1], TABLE_CENTER[1] + TABLE_HALF_SIZES[1])
NEAR_SLICE_Z = 0.02  # m: demonstration states this close to the slice's height are drawn on it


@dataclass
class ValueMap:
    xs: np.ndarray  # (nx,) gripper x, m
    ys: np.ndarray  # (ny,) gripper y, m
    values: np.ndarray  # (ny, nx): V with the gripper at (xs[j], ys[i])
    grip: np.ndarray  # the current gripper position (the slice is at its z)
    goal: np.ndarray
    object: np.ndarray | None
    demo_xy: np.ndarray  # (N, 2) demonstration gripper positions near the slice
    title: str


def grid_states(task: FetchTask, state: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Copies of `state` with the gripper moved to every (x, y) of the grid, row-major over ys then xs."""
    gx, gy = np.meshgrid(xs, ys)
    states = np.repeat(np.asarray(state, dtype=np.float32)[None], gx.size, axis=0)
    states[:, GRIP_POS.start] = gx.ravel()
    states[:, GRIP_POS.start + 1] = gy.ravel()
    if task.has_object:  # keep the relative position consistent with the moved gripper
        states[:, OBJECT_REL_POS] = states[:, OBJECT_POS] - states[:, GRIP_POS]
    return states


@torch.no_grad()
def values_of(policy, preprocessor, states: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """V(s, g) of raw (unnormalised) states through the policy's own preprocessor: (N,)."""
    goals = np.repeat(np.asarray(goal, dtype=np.float32)[None], len(states), axis=0)
    batch = preprocessor({OBS_STATE: torch.as_tensor(states), OBS_GOAL: torch.as_tensor(goals)})
    c = policy.config
    return policy.value(c.state(batch), c.goal(batch)).cpu().numpy()


def value_map(policy, preprocessor, task: FetchTask, state: np.ndarray, goal: np.ndarray, size: int = 48,
              demo_states: np.ndarray | None = None, title: str = "V") -> ValueMap:
    """V on a size x size grid over the table top at the gripper's current height."""
    xs = np.linspace(*TABLE_X, size, dtype=np.float32)
    ys = np.linspace(*TABLE_Y, size, dtype=np.float32)
    values = values_of(policy, preprocessor, grid_states(task, state, xs, ys), goal).reshape(len(ys), len(xs))
    grip = np.asarray(state[GRIP_POS])
    demo_xy = np.zeros((0, 2))
    if demo_states is not None and len(demo_states):
        near = np.abs(demo_states[:, GRIP_POS.start + 2] - grip[2]) < NEAR_SLICE_Z
        demo_xy = demo_states[near][:, GRIP_POS.start:GRIP_POS.start + 2]
    obj = np.asarray(state[OBJECT_POS]) if task.has_object else None
    return ValueMap(xs, ys, values, grip, np.asarray(goal), obj, demo_xy, title)


def render(maps: list[ValueMap], suptitle: str = ""):
    """One panel per map side by side, each with its colour bar, axes in metres; returns the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(maps), figsize=(5.2 * len(maps), 5.6), squeeze=False)
    for ax, m in zip(axes[0], maps, strict=True):
        extent = (m.xs[0], m.xs[-1], m.ys[0], m.ys[-1])
        im = ax.imshow(m.values, origin="lower", extent=extent, cmap="viridis", aspect="equal")
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="V (steps to go, negative)")
        if len(m.demo_xy):
            ax.scatter(m.demo_xy[:, 0], m.demo_xy[:, 1], s=2, c="white", alpha=0.35, label="demonstrations near this z")
        ax.scatter(*m.grip[:2], marker="x", s=80, c="red", label="gripper")
        if m.object is not None:
            ax.scatter(*m.object[:2], marker="s", s=60, facecolors="none", edgecolors="orange", label="object")
        ax.scatter(*m.goal[:2], marker="*", s=120, c="magenta", label="goal")
        ax.set_xlabel("gripper x (m)")
        ax.set_ylabel("gripper y (m)")
        ax.set_title(m.title)
        ax.legend(loc="upper right", fontsize=7)
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    return fig


def figure_rgb(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
