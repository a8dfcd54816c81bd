"""LeRobot plugin entry: lerobot-train / lerobot-eval import `lerobot_policy_*` distributions by name."""

import vins_lerobot.envs.lerobot_env  # noqa: F401  (registers the `fetch` env type)
import vins_lerobot.policies  # noqa: F401  (registers the bc, vins and iql policy types)
