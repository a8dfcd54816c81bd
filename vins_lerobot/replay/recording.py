"""Rerun recordings of episodes (Fetch, Meta-World): a 3D scene, scalar plots and the camera, on a `frame`
timeline."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from vins_lerobot.atomic import writing
from vins_lerobot.envs.fetch import ACTION_NAMES

TIMELINE = "frame"
APP_ID = "vins_lerobot"
OBJECT_HALF_SIZE = 0.025  # the object is drawn as a 5 cm box
GRIPPER_COLOR, OBJECT_COLOR, GOAL_COLOR = (60, 120, 255), (240, 170, 40), (230, 40, 40)


@dataclass
class Frame:
    """One step: the observation before the action, the action, and what it led to."""

    grip: np.ndarray  # (3,) gripper position, m
    goal: np.ndarray  # (3,) desired goal
    achieved: np.ndarray  # (3,) achieved goal (the object, or the gripper in Reach)
    action: np.ndarray  # (4,)
    reward: float
    success: bool
    object: np.ndarray | None = None  # (3,) block position; None in Reach
    image: np.ndarray | None = None  # (H, W, 3) uint8 camera frame


@contextlib.contextmanager
def recording_file(out: Path):
    """A RecordingStream saving to `out`, written beside it and renamed into place only when complete."""
    with writing(out) as partial:
        rec = rr.RecordingStream(APP_ID)
        rec.save(str(partial))
        try:
            yield rec
            rec.flush()
        finally:
            rec.disconnect()  # an error or an interrupt: `writing` removes the partial file


def value_colors(values: np.ndarray) -> np.ndarray:
    """Viridis colours of `values` scaled to their own range: (N, 3) uint8."""
    from matplotlib import colormaps

    v = np.asarray(values, dtype=np.float64)
    span = v.max() - v.min()
    unit = (v - v.min()) / span if span > 0 else np.zeros_like(v)
    return (colormaps["viridis"](unit)[:, :3] * 255).astype(np.uint8)


class EpisodeRecorder:
    """Logs one episode under `prefix`: scene/, plots/, camera/, and for vins vins/."""

    def __init__(self, rec: rr.RecordingStream, prefix: str, task):
        self.rec, self.prefix = rec, prefix
        self.action_metres = task.action_metres  # a unit action moves the gripper's target this far
        self.grip_trail: list[np.ndarray] = []
        self.object_trail: list[np.ndarray] = []
        center, half_sizes = task.table
        rec.log(f"{prefix}/scene/table", rr.Boxes3D(centers=[center], half_sizes=[half_sizes],
                                                     colors=[(150, 120, 90)], fill_mode="solid"), static=True)

    def path(self, name: str) -> str:
        return f"{self.prefix}/{name}"

    def log_frame(self, t: int, frame: Frame) -> None:
        rec, p = self.rec, self.path
        rec.set_time(TIMELINE, sequence=t)
        self.grip_trail.append(np.asarray(frame.grip, dtype=np.float32))
        rec.log(p("scene/gripper"), rr.Points3D([frame.grip], radii=0.012, colors=[GRIPPER_COLOR]))
        rec.log(p("scene/goal"), rr.Points3D([frame.goal], radii=0.015, colors=[GOAL_COLOR]))
        rec.log(p("scene/gripper_trail"), rr.LineStrips3D([np.stack(self.grip_trail)], colors=[GRIPPER_COLOR]))
        rec.log(p("scene/action"), rr.Arrows3D(origins=[frame.grip], vectors=[np.asarray(frame.action[:3]) * self.action_metres],
                                               colors=[(255, 255, 255)]))
        if frame.object is not None:
            self.object_trail.append(np.asarray(frame.object, dtype=np.float32))
            rec.log(p("scene/object"), rr.Boxes3D(centers=[frame.object], half_sizes=[(OBJECT_HALF_SIZE,) * 3],
                                                  colors=[OBJECT_COLOR], fill_mode="solid"))
            rec.log(p("scene/object_trail"), rr.LineStrips3D([np.stack(self.object_trail)], colors=[OBJECT_COLOR]))
        for name, value in zip(ACTION_NAMES, frame.action, strict=True):
            rec.log(p(f"plots/action/{name}"), rr.Scalars(float(value)))
        rec.log(p("plots/reward"), rr.Scalars(float(frame.reward)))
        rec.log(p("plots/success"), rr.Scalars(float(frame.success)))
        distance = float(np.linalg.norm(np.asarray(frame.achieved) - np.asarray(frame.goal)))
        rec.log(p("plots/distance_to_goal"), rr.Scalars(distance))
        if frame.image is not None:
            rec.log(p("camera/front"), rr.Image(frame.image))

    def log_search(self, t: int, value_s: float, predicted_grip: np.ndarray, values: np.ndarray, chosen: int) -> None:
        """VINS's choice: V(s), each candidate's predicted next gripper position coloured by its V, the winner."""
        rec, p = self.rec, self.path
        rec.set_time(TIMELINE, sequence=t)
        rec.log(p("vins/value"), rr.Scalars(float(value_s)))
        rec.log(p("scene/candidates"), rr.Points3D(predicted_grip, radii=0.002, colors=value_colors(values)))
        rec.log(p("scene/chosen"), rr.Points3D([predicted_grip[chosen]], radii=0.006, colors=[(255, 0, 255)]))

    def log_image(self, t: int, name: str, rgb: np.ndarray) -> None:
        self.rec.set_time(TIMELINE, sequence=t)
        self.rec.log(self.path(name), rr.Image(rgb))
