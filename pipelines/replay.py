"""Record a dataset's episodes, or a policy's rollouts, as a Rerun recording (.rrd); value maps of V.

    python pipelines/replay.py --dataset.root datasets/fetch_push_200 --episode 3 --out replay.rrd
    python pipelines/replay.py --policy.path=<checkpoint> --env push --seed 123 --out rollout.rrd --value_map
    python pipelines/replay.py --policy.path=<vins> --value_map_vs=<vins w/o NS> --env push --seed 123 --out vs.rrd

Open a recording with `rerun replay.rrd` (the viewer comes with rerun-sdk), or pass --spawn.
"""

import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from vins_lerobot.cli import parse_config, refused


def main(argv=None) -> int:
    from vins_lerobot.replay.replay import (
        ReplayError,
        ValueMapRequest,
        checkpoint_config,
        open_dataset,
        parse_episodes,
        policy_title,
        replay_dataset,
        replay_rollouts,
        require_value_function,
    )

    @dataclass
    class ReplayCommand:
        # a dataset made by make_demos (with --episode: what to replay; else the value maps' overlay)
        dataset_root: Path | None = None
        episode: list[str] | None = None  # episode indices (3, '1 4 7', '1,4,7') or 'all'
        policy_path: Path | None = None  # a pretrained_model folder
        task: str | None = None  # the rollouts' task: a Fetch task or metaworld/<task> (default: the policy's dataset's)
        seed: list[int] = field(default_factory=lambda: [0])  # reset seeds of the rollouts
        value_map: bool = False  # add maps of V over gripper x-y (needs a vins policy)
        # a second vins checkpoint (e.g. w/o negative sampling), mapped side by side; implies --value_map
        value_map_vs: Path | None = None
        value_map_every: int = 10  # a map every N steps
        value_map_size: int = 48  # grid points per axis
        out: Path | None = None  # the .rrd file to write; PNGs go beside it
        overwrite: bool = False  # replace an existing --out
        spawn: bool = False  # open the recording in the Rerun viewer when done

    a = parse_config(ReplayCommand, argv, __doc__,
                     flags={"dataset.root": "dataset_root", "policy.path": "policy_path", "env": "task"})
    if a.out is None:
        return refused("pass --out: the .rrd file to write")
    try:
        if a.out.exists() and not a.overwrite:
            raise ReplayError(f"--out {a.out} exists; pass --overwrite to replace it")
        if a.out.suffix != ".rrd":
            raise ReplayError(f"--out must be a .rrd file, got {a.out}")
        from vins_lerobot.disk import unwritable

        if reason := unwritable(a.out):
            raise ReplayError(f"--out {a.out} cannot be written ({reason}); choose another path")
        if any(seed < 0 for seed in a.seed):
            raise ReplayError(f"--seed must be env reset seeds >= 0, got {a.seed}")
        if a.value_map_every < 1 or a.value_map_size < 2:
            raise ReplayError("--value_map_every must be >= 1 and --value_map_size >= 2")
        from vins_lerobot.memory import TooLarge, check_fits

        try:  # every grid point's state, V's activations over them and the picture: about 1,000 floats a point
            check_fits(f"--value_map_size {a.value_map_size}", 1000.0 * a.value_map_size ** 2,
                       "lower --value_map_size (48 by default)")
        except TooLarge as e:
            raise ReplayError(str(e)) from None
        if a.episode is None and a.policy_path is None:
            raise ReplayError("nothing to replay: pass --dataset.root with --episode, or --policy.path")
        if a.episode is not None and a.dataset_root is None:
            raise ReplayError("--episode needs --dataset.root")
        want_map = a.value_map or a.value_map_vs is not None
        paths = [x for x in (a.policy_path, a.value_map_vs) if x is not None]
        configs = [checkpoint_config(x) for x in paths]
        if want_map:
            if a.policy_path is None:
                raise ReplayError("--value_map needs --policy.path (a vins checkpoint: its V is mapped)")
            for path, config in zip(paths, configs, strict=True):
                require_value_function(config, path)
        dataset = task = None
        if a.dataset_root is not None:
            dataset, task = open_dataset(a.dataset_root)
            if a.episode is not None:
                parse_episodes(a.episode, dataset.meta.total_episodes)  # range-checked before any work
        elif a.policy_path is not None:
            from vins_lerobot.checkpoints import checkpoint_dataset_root, trained_env

            root = checkpoint_dataset_root(a.policy_path)
            if root is not None and (root / "meta/info.json").is_file():
                dataset, task = open_dataset(root)  # the training data: the value maps' overlay
            elif a.task is None and (env_id := trained_env(a.policy_path)[0]) is not None:
                a.task = env_id  # the dataset is gone: the checkpoint's own record names its task, as for evaluate.py
        if a.task is not None:
            from vins_lerobot.envs.tasks import get_task

            try:
                task = get_task(a.task)
            except ValueError as e:
                raise ReplayError(str(e)) from None
        if task is None:
            raise ReplayError("pass --env: the policy's dataset is not found to tell its task")
        from vins_lerobot.checkpoints import CheckpointError, check_policy_matches_task

        for path, config in zip(paths, configs, strict=True):
            try:
                check_policy_matches_task(config, task, path)
            except CheckpointError as e:
                raise ReplayError(str(e)) from None
    except ReplayError as e:
        return refused(str(e))

    from vins_lerobot.checkpoints import load_policy

    loaded = [load_policy(path) for path in paths]
    maps = None
    if want_map:
        from vins_lerobot.replay.replay import dataset_observations

        maps = ValueMapRequest(every=a.value_map_every, size=a.value_map_size, png_prefix=a.out.with_suffix(""),
                               policies=[(policy_title(pol, path), pol, pre) for path, (pol, pre, _) in
                                         zip(paths, loaded, strict=True)],
                               demo_frames=dataset_observations(dataset, task) if dataset is not None else None)
    if a.episode is not None:
        result = replay_dataset(a.dataset_root, a.episode, a.out, maps)
        print(f"recorded {len(result['frames'])} episode(s) of {a.dataset_root}, "
              f"{sum(result['frames'].values())} frames: {a.out}")
    else:
        policy, pre, post = loaded[0]
        result = replay_rollouts(policy, pre, post, task, a.seed, a.out, maps)
        for name, r in result["rollouts"].items():
            outcome = f"success at step {r['steps_to_success']}" if r["success"] else "no success"
            print(f"{name}: {r['frames']} frames, {outcome}")
        print(f"recording: {a.out}")
    for png in result["pngs"]:
        print(f"value map: {png}")
    if a.spawn:
        beside = Path(sys.executable).parent / "rerun"  # the venv's viewer, even when the venv is not activated
        viewer = str(beside) if beside.is_file() else shutil.which("rerun")
        if viewer is None:
            print("no Rerun viewer on PATH (pip install rerun-sdk); open the file later with `rerun <file>`")
        else:
            subprocess.Popen([viewer, str(a.out)])
    else:
        print(f"open it with: rerun {a.out}")
    return 0


if __name__ == "__main__":
    from vins_lerobot.cli import run_cli

    sys.exit(run_cli(main, "nothing was written at --out"))
