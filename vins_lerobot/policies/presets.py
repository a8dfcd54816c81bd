"""Task presets: the tuned choices of a task family, selected by the dataset's LeRobot `robot_type`.

A preset fills only the config fields a user left unset (None); every other dataset gets the generic defaults
(every state feature, every dim, min-max normalised actions; docs/method.md). Names only: a policy module never
imports an env.
"""

from __future__ import annotations

_XYZ = ("x", "y", "z")
DEFAULT_N_CANDIDATES = 200  # the paper's k, the search's size where no preset sets one

# Fetch (gymnasium-robotics; `pipelines/make_demos.py --env reach|push|pick` writes robot_type "fetch").
FETCH_ACTION_NAMES = ["dx", "dy", "dz", "gripper"]
# V sees positions, not velocities: the paper found a subset of the state helped, and the relative position is left
# out because it is derivable from the two positions and would not move consistently under a perturbation of the
# gripper alone. Names missing from a task's state (Reach has no object) are skipped.
FETCH_VALUE_STATE_NAMES = [*(f"grip_pos_{c}" for c in _XYZ), *(f"object_pos_{c}" for c in _XYZ),
                           "gripper_state_r", "gripper_state_l"]
# Negative samples move the gripper (the part of the state the policy controls directly).
FETCH_PERTURB_STATE_NAMES = [f"grip_pos_{c}" for c in _XYZ]

# Meta-World v3 (`make_demos.py --env metaworld/<task>` writes robot_type "metaworld"): observation.state is the hand
# and gripper, observation.environment_state the objects, the previous frame and the goal. As for Fetch, V sees the
# current positions and the goal (not the previous frame, which a perturbation of the hand would contradict), and
# negative samples move the hand.
METAWORLD_VALUE_STATE_NAMES = [*(f"hand_{c}" for c in _XYZ), "gripper_opening", *(f"object1_{c}" for c in _XYZ),
                               *(f"object2_{c}" for c in _XYZ), *(f"goal_{c}" for c in _XYZ)]
METAWORLD_PERTURB_STATE_NAMES = [f"hand_{c}" for c in _XYZ]
# A Meta-World step costs about 1-3 ms: 50 candidates keep the search under it on every task measured, where the
# paper's 200 cost up to 2.4x the step (benchmarks/metaworld_step.py); results/metaworld.md compares the two.
METAWORLD_N_CANDIDATES = 50

PRESETS: dict[str, dict] = {
    "fetch": {
        "state_keys": ["observation.state"],  # the env's observation vector; achieved_goal is derivable from it
        "goal_key": "observation.environment_state",  # desired_goal, under LeRobot's key for what is not the robot
        "action_normalization": "IDENTITY",  # already in [-1, 1]
        "action_names": FETCH_ACTION_NAMES,
        "value_state_names": FETCH_VALUE_STATE_NAMES,
        "perturb_state_names": FETCH_PERTURB_STATE_NAMES,
    },
    "metaworld": {
        "state_keys": ["observation.state", "observation.environment_state"],
        "action_normalization": "IDENTITY",  # already in [-1, 1]
        "action_names": FETCH_ACTION_NAMES,  # the same dx, dy, dz, gripper
        "value_state_names": METAWORLD_VALUE_STATE_NAMES,
        "perturb_state_names": METAWORLD_PERTURB_STATE_NAMES,
        "n_candidates": METAWORLD_N_CANDIDATES,
    },
}


def preset_for(robot_type: str | None) -> dict:
    return PRESETS.get(robot_type or "", {})
