"""The "oracle model" ablation: the true simulator in place of M to score VINS's candidate actions.

For each env and candidate, the MuJoCo state is restored (mj_setState + mj_forward, so the derived
body positions the mocap action reads are current) and the env's own `step` applies the action exactly
as it does in a rollout; the resulting observation is the candidate's next state. About 1 ms per
candidate here, so oracle evaluation uses fewer candidates (`n_candidates`) than the learned model.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from vins_lerobot.data.features import OBS_GOAL, OBS_STATE

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def simulate_candidates(env, actions: np.ndarray) -> np.ndarray:
    """Next `observation` vectors for each action (k, m), leaving the env's state as it was."""
    u = env.unwrapped
    state = np.empty(mujoco.mj_stateSize(u.model, STATE_SPEC))
    mujoco.mj_getState(u.model, u.data, state, STATE_SPEC)
    next_states = []
    for a in actions:
        mujoco.mj_setState(u.model, u.data, state, STATE_SPEC)
        mujoco.mj_forward(u.model, u.data)
        next_states.append(u.step(a)[0]["observation"])
    mujoco.mj_setState(u.model, u.data, state, STATE_SPEC)
    mujoco.mj_forward(u.model, u.data)
    return np.stack(next_states)


@torch.no_grad()
def oracle_induced_action(policy, preprocessor, envs: list, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """VINS's induced action with V scoring simulated next states instead of M's predictions."""
    c = policy.config
    s, g = c.state(batch), c.goal(batch)  # normalised
    candidates = policy.candidates(s, g)  # (B, k, m)
    b, k, _ = candidates.shape
    raw_next = np.stack([simulate_candidates(env, candidates[i].cpu().numpy()) for i, env in enumerate(envs)])
    raw_next = torch.as_tensor(raw_next.reshape(b * k, -1), dtype=torch.float32)
    goal_dummy = torch.zeros(b * k, g.shape[-1])
    normalised = c.state(preprocessor({OBS_STATE: raw_next, OBS_GOAL: goal_dummy})).reshape(b, k, -1)
    scores = policy.value(normalised, g[:, None].expand(b, k, g.shape[-1]))
    best = policy.choose(scores)
    return candidates[torch.arange(b), best]
