"""One step from the same state for each of several actions, the state left as it was: what the oracle model
needs of a simulator. The MuJoCo state is restored with mj_setState + mj_forward (so the derived body positions
a mocap action reads are current); a family adds the Python-side state its env's step reads or changes."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def candidate_steps(model, data, step: Callable, actions: np.ndarray,
                    python_state: tuple[Callable, Callable] | None = None) -> list:
    """`step(a)`'s observation for each action, each from the state the env is in now, which it is in after."""
    import mujoco

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    get, put = python_state or (lambda: None, lambda saved: None)
    saved = get()

    def restore() -> None:
        mujoco.mj_setState(model, data, state, spec)
        mujoco.mj_forward(model, data)
        put(saved)

    observations = []
    try:
        for a in actions:
            restore()
            observations.append(step(a))
    finally:
        restore()
    return observations
