"""LeRobot plugin entry: lerobot-train / lerobot-eval import `lerobot_policy_*` distributions by name. It registers
our policy and env types, and loads no simulator, task table or gymnasium to do so."""

import sys

import vins_lerobot.envs.lerobot_config  # noqa: F401  (registers the `fetch` and `meta_world` env types)
import vins_lerobot.policies  # noqa: F401  (registers the bc, vins and iql policy types)
from vins_lerobot.policies.common import FeatureMismatch


def _one_line_for_our_refusals(exc_type, exc, tb, _previous=sys.excepthook):
    """A stock tool that meets our policies' refusal of another task's features ends in its one line, not a
    traceback; every other exception is shown as before."""
    if issubclass(exc_type, FeatureMismatch):
        from pathlib import Path

        print(f"{Path(sys.argv[0]).name}: error: {exc}", file=sys.stderr)
        return
    _previous(exc_type, exc, tb)


sys.excepthook = _one_line_for_our_refusals
