"""Diagnostics of a vins checkpoint on held-out expert transitions.

    python pipelines/make_demos.py --env push --n 50 --seed 999 --out datasets/fetch_push_heldout
    python pipelines/diagnose.py --policy.path=<vins pretrained_model> --dataset.root=datasets/fetch_push_heldout
    python pipelines/diagnose.py ... --transitions=<VINS+RL run>/checkpoints/<step>/training_state/replay_buffer.safetensors
"""

import sys
from dataclasses import dataclass
from pathlib import Path

from vins_lerobot.cli import parse_config, refused


def main(argv=None) -> int:
    @dataclass
    class DiagnoseCommand:
        policy_path: Path  # a vins pretrained_model folder
        dataset_root: Path  # held-out expert demonstrations of the policy's task
        json: Path | None = None  # also write the numbers here
        transitions: Path | None = None  # a VINS+RL replay buffer: M's error on the agent's own last transitions too
        transitions_last: int = 10_000  # how many of the buffer's last transitions
        overwrite: bool = False  # replace an existing --json file

    a = parse_config(DiagnoseCommand, argv, __doc__, flags={"policy.path": "policy_path", "dataset.root": "dataset_root"})
    from vins_lerobot.checkpoints import CheckpointError, check_checkpoint
    from vins_lerobot.data.check import IncompleteDatasetError, require_complete_dataset

    try:  # both complete before any work: LeRobot would look for a missing file on the Hub
        config = check_checkpoint(a.policy_path)
        require_complete_dataset(a.dataset_root)
        from vins_lerobot.checkpoints import check_policy_matches_task
        from vins_lerobot.data.check import dataset_env_id
        from vins_lerobot.envs.tasks import get_task

        env_id = dataset_env_id(a.dataset_root)
        if env_id:
            check_policy_matches_task(config, get_task(env_id), a.policy_path)
    except (CheckpointError, IncompleteDatasetError) as e:
        return refused(str(e))
    if a.transitions_last < 1:
        return refused(f"--transitions_last must be a whole number >= 1, got {a.transitions_last}")
    if a.json is not None and a.json.exists() and not a.overwrite:
        return refused(f"--json {a.json} exists; pass --overwrite to replace it or choose another path")
    if a.json is not None:
        from vins_lerobot.disk import unwritable

        reason = unwritable(a.json)
        if reason:
            return refused(f"--json {a.json} cannot be written ({reason}); choose another path")
    from vins_lerobot.eval.diagnose import diagnose, format_report

    try:
        report = diagnose(a.policy_path, a.dataset_root, transitions=a.transitions,
                          transitions_last=a.transitions_last)
    except ValueError as e:
        return refused(str(e))
    print(format_report(report))
    if a.json:
        from vins_lerobot.atomic import write_json

        write_json(a.json, report, indent=2)
    return 0


if __name__ == "__main__":
    from vins_lerobot.cli import run_cli

    sys.exit(run_cli(main, "nothing was written"))
