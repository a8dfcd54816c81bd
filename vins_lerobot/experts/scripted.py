"""Scripted Fetch experts: phased proportional control, as functions of the current observation.

Each expert is stateless (the phase is read off the observation), so the clean action it labels a
noise-perturbed state with is exactly what it would do from there: that is what `--noise` relies on.
"""

from __future__ import annotations

import numpy as np

from vins_lerobot.envs.fetch import ACTION_SCALE, GRIP_POS, GRIPPER_STATE, OBJECT_POS


def _move(grip: np.ndarray, target: np.ndarray, gain: float = 1.0, max_step: float = 1.0) -> np.ndarray:
    """Proportional step toward `target`, in action units, clipped to the action box."""
    delta = gain * (target - grip) / ACTION_SCALE
    norm = np.linalg.norm(delta)
    if norm > max_step:
        delta = delta * (max_step / norm)
    return np.clip(delta, -1.0, 1.0)


class ReachExpert:
    name = "reach_p_control"
    version = "1"

    def __call__(self, obs: dict) -> np.ndarray:
        grip = obs["observation"][GRIP_POS]
        action = np.zeros(4)
        action[:3] = _move(grip, obs["desired_goal"])
        return action


class PushExpert:
    """Rise, go behind the block on the line through it to the goal, descend, push, hold."""

    name = "push_phased"
    version = "1"
    lift = 0.05  # height above the block centre while travelling, m
    standoff = 0.06  # gripper distance behind the block centre before pushing, m
    contact = 0.035  # gripper distance behind the block centre while pushing, m
    lateral_tol = 0.012  # off-line error that makes the gripper back off and re-approach, m
    hold_radius = 0.01  # block this close to the goal: stop, m

    def __call__(self, obs: dict) -> np.ndarray:
        o = obs["observation"]
        grip, block, goal = o[GRIP_POS], o[OBJECT_POS], obs["desired_goal"]
        action = np.zeros(4)
        to_goal = goal[:2] - block[:2]
        dist = np.linalg.norm(to_goal)
        if dist < self.hold_radius:
            return action
        u = to_goal / dist
        n = np.array([-u[1], u[0]])
        rel = grip[:2] - block[:2]
        along, across = rel @ u, rel @ n
        behind = block[:2] - self.standoff * u
        low = grip[2] < block[2] + 0.015
        aligned = abs(across) < self.lateral_tol and -self.standoff - 0.02 < along < -0.015
        if aligned and low:
            # Push: aim the gripper at the point that leaves the block on the goal, slowing near it.
            target = np.append(goal[:2] - self.contact * u + 0.5 * across * 0 - across * n, block[2])
            speed = float(np.clip(dist / 0.05, 0.25, 0.6))
            action[:3] = _move(grip, target, max_step=speed)
        elif np.linalg.norm(grip[:2] - behind) < 0.012:
            # Above (or at) the standoff point: descend beside the block.
            action[:3] = _move(grip, np.append(behind, block[2]))
        elif grip[2] < block[2] + self.lift - 0.01:
            # Too low to travel without knocking the block: rise in place first.
            action[:3] = _move(grip, np.append(grip[:2], block[2] + self.lift))
        else:
            action[:3] = _move(grip, np.append(behind, block[2] + self.lift))
        return action


class PickAndPlaceExpert:
    """Open above the block, descend, close, lift to the goal, hold."""

    name = "pick_phased"
    version = "1"
    hover = 0.06  # height above the block while approaching, m
    grasp_xy_tol = 0.01
    grasp_z_tol = 0.008

    def __call__(self, obs: dict) -> np.ndarray:
        o = obs["observation"]
        grip, block, goal = o[GRIP_POS], o[OBJECT_POS], obs["desired_goal"]
        finger_width = float(o[GRIPPER_STATE].sum())
        action = np.zeros(4)
        rel = block - grip
        xy_err = np.linalg.norm(rel[:2])
        held = xy_err < 0.02 and abs(rel[2]) < 0.02 and finger_width < 0.06
        if held:
            action[:3] = _move(grip, goal + (grip - block))
            action[3] = -1.0
        elif xy_err > self.grasp_xy_tol:
            # Approach from above with the fingers open.
            z = max(grip[2], block[2] + self.hover) if xy_err > 0.03 else block[2] + self.hover
            action[:3] = _move(grip, np.append(block[:2], z))
            action[3] = 1.0
        elif abs(rel[2]) > self.grasp_z_tol:
            action[:3] = _move(grip, block)
            action[3] = 1.0 if finger_width < 0.09 else 0.0
        else:
            # At the block: close the fingers, keep position.
            action[:3] = _move(grip, block)
            action[3] = -1.0
        return action


EXPERTS = {"reach": ReachExpert, "push": PushExpert, "pick": PickAndPlaceExpert}


def make_expert(task_name: str):
    return EXPERTS[task_name]()
