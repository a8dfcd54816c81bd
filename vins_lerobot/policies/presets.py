"""Task presets: the tuned choices of a task family, chosen by the dataset's features and their names.

A preset applies where the dataset has every feature name it `requires` (a robot_type alone says nothing of the
layout: a real robot labelled "Fetch" gets the generic defaults), and fills only the config fields a user left unset
(None); every other dataset gets the generic defaults (every state feature, every dim, min-max normalised actions;
docs/method.md). The checkpoint records the preset's name (`preset`). Names only: a policy module never imports an env.
"""

from __future__ import annotations

_XYZ = ("x", "y", "z")
DEFAULT_N_CANDIDATES = 200  # the paper's k, the search's size where no preset sets one

# Fetch (gymnasium-robotics; `pipelines/make_demos.py --env reach|push|pick`).
FETCH_ACTION_NAMES = ["dx", "dy", "dz", "gripper"]
# V sees positions, not velocities: the paper found a subset of the state helped, and the relative position is left
# out because it is derivable from the two positions and would not move consistently under a perturbation of the
# gripper alone. Names missing from a task's state (Reach has no object) are skipped.
FETCH_VALUE_STATE_NAMES = [*(f"grip_pos_{c}" for c in _XYZ), *(f"object_pos_{c}" for c in _XYZ),
                           "gripper_state_r", "gripper_state_l"]
# Negative samples move the gripper (the part of the state the policy controls directly).
FETCH_PERTURB_STATE_NAMES = [f"grip_pos_{c}" for c in _XYZ]

# Meta-World v3 (`make_demos.py --env metaworld/<task>`): observation.state is the hand
# and gripper, observation.environment_state the objects, the previous frame and the goal. As for Fetch, V sees the
# current positions and the goal (not the previous frame, which a perturbation of the hand would contradict), and
# negative samples move the hand.
METAWORLD_VALUE_STATE_NAMES = [*(f"hand_{c}" for c in _XYZ), "gripper_opening", *(f"object1_{c}" for c in _XYZ),
                               *(f"object2_{c}" for c in _XYZ), *(f"goal_{c}" for c in _XYZ)]
METAWORLD_PERTURB_STATE_NAMES = [f"hand_{c}" for c in _XYZ]
# A Meta-World step costs about 1-3 ms: 50 candidates keep the search under it on every task measured, where the
# paper's 200 cost up to 2.4x the step (benchmarks/metaworld_step.py); results/metaworld.md compares the two.
METAWORLD_N_CANDIDATES = 50

FETCH = "Fetch (gymnasium-robotics)"
METAWORLD = "Meta-World v3"
PRESETS: dict[str, dict] = {
    FETCH: {
        "requires": {"observation.state": [*(f"grip_pos_{c}" for c in _XYZ), "gripper_state_r"],
                     "observation.environment_state": [f"goal_{c}" for c in _XYZ]},
        "state_keys": ["observation.state"],  # the env's observation vector; achieved_goal is derivable from it
        "goal_key": "observation.environment_state",  # desired_goal, under LeRobot's key for what is not the robot
        "action_normalization": "IDENTITY",  # already in [-1, 1]
        "action_names": FETCH_ACTION_NAMES,
        "value_state_names": FETCH_VALUE_STATE_NAMES,
        "perturb_state_names": FETCH_PERTURB_STATE_NAMES,
    },
    METAWORLD: {
        "requires": {"observation.state": [*(f"hand_{c}" for c in _XYZ), "gripper_opening"],
                     "observation.environment_state": [*(f"object1_{c}" for c in _XYZ), *(f"goal_{c}" for c in _XYZ)]},
        "state_keys": ["observation.state", "observation.environment_state"],
        "action_normalization": "IDENTITY",  # already in [-1, 1]
        "action_names": FETCH_ACTION_NAMES,  # the same dx, dy, dz, gripper
        "value_state_names": METAWORLD_VALUE_STATE_NAMES,
        "perturb_state_names": METAWORLD_PERTURB_STATE_NAMES,
        "n_candidates": METAWORLD_N_CANDIDATES,
    },
}
NO_PRESET = "none"  # --policy.preset=none: the generic defaults whatever the dataset


def matching_preset(features: dict) -> str | None:
    """The preset whose required feature names the dataset has, if one's are (a dataset's `features` table)."""
    def names(key: str) -> set:
        found = (features.get(key) or {}).get("names") or []
        groups = found.values() if isinstance(found, dict) else [found]  # LeRobot's dict of lists, or one list
        return {n for g in groups for n in (g if isinstance(g, list) else [g]) if isinstance(n, str)}

    return next((name for name, preset in PRESETS.items()
                 if all(set(required) <= names(key) for key, required in preset["requires"].items())), None)


def preset_fields(name: str | None) -> dict:
    """The config fields a preset fills (none for None or NO_PRESET)."""
    return {k: v for k, v in PRESETS.get(name or "", {}).items() if k != "requires"}
