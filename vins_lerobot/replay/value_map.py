"""Value maps: V over a grid of gripper (hand) x-y positions, the rest of the state held at the current one.

The paper's Figure 1 in our terms: with negative sampling V falls off away from the demonstrations;
without it, V extrapolates arbitrarily there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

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


def grid_states(task, frames: dict, xs: np.ndarray, ys: np.ndarray) -> dict:
    """Copies of one frame's observation features with the gripper moved to every (x, y) of the grid, row-major
    over ys then xs."""
    gx, gy = np.meshgrid(xs, ys)
    return task.move_gripper(frames, gx.ravel(), gy.ravel())


@torch.no_grad()
def values_of(policy, preprocessor, frames: dict) -> np.ndarray:
    """V(s, g) of raw (unnormalised) observation features through the policy's own preprocessor: (N,)."""
    c = policy.config
    batch = preprocessor({k: torch.as_tensor(v) for k, v in frames.items() if k in c.input_features})
    return policy.value(policy.state(batch), policy.goal(batch)).cpu().numpy()


def value_map(policy, preprocessor, task, frames: dict, size: int = 48, demo_frames: dict | None = None,
              title: str = "V") -> ValueMap:
    """V on a size x size grid over the task's workspace at the gripper's current height."""
    (x0, x1), (y0, y1) = task.workspace_xy
    xs = np.linspace(x0, x1, size, dtype=np.float32)
    ys = np.linspace(y0, y1, size, dtype=np.float32)
    values = values_of(policy, preprocessor, grid_states(task, frames, xs, ys)).reshape(len(ys), len(xs))
    scene = task.scene(frames)
    grip = np.asarray(scene["grip"])
    demo_xy = np.zeros((0, 2))
    if demo_frames is not None:
        demo_grip = np.asarray(task.scene(demo_frames)["grip"])
        demo_xy = demo_grip[np.abs(demo_grip[:, 2] - grip[2]) < NEAR_SLICE_Z][:, :2]
    obj = np.asarray(scene["object"]) if scene["object"] is not None else None
    return ValueMap(xs, ys, values, grip, np.asarray(scene["goal"]), obj, demo_xy, title)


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
