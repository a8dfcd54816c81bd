"""Roll a trained policy out in MuJoCo and report its success rate.

    python pipelines/evaluate.py --policy.path=outputs/vins_push/checkpoints/last/pretrained_model --env push --eval.n_episodes 2000
    python pipelines/evaluate.py --policy.path=... --perturb gripper:0.1      # pushed off course at step 10 (~6.5 cm)
    python pipelines/evaluate.py --policy.path=... --perturb object:0.06      # the block moved 6 cm at step 10
    python pipelines/evaluate.py --policy.path=... --policy.search=off        # a field of the policy's config, this run only
    python pipelines/evaluate.py --expert --env push --perturb object:0.06    # the scripted expert, same episodes
"""

import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from vins_lerobot.cli import ConfigError, parse_config, refused


def parse_value(value: str) -> object:
    """JSON where it parses, a list of bare words as LeRobot's CLI reads [dx,dy,dz], else the string itself."""
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        pass
    if value.startswith("[") and value.endswith("]"):
        return [parse_value(item.strip()) for item in value[1:-1].split(",") if item.strip()]
    return value


def policy_override(overrides: dict):
    """parse_config's taker of the flags its config lacks: `--policy.<field>=<value>` sets a field of the
    checkpoint's policy config for this evaluation (checked by the config's own rules); `--set <field>=<value>`
    is the old spelling of the same, and says so."""

    def take(name: str, value: str) -> bool:
        if name == "set":
            key, sep, value = value.partition("=")
            if not sep or not key:
                raise ConfigError(f"--set expects FIELD=VALUE, got {value!r}; spell it --policy.FIELD=VALUE")
            print(f"--set {key}={value} is deprecated: spell it --policy.{key}={value}", file=sys.stderr)
            name = f"policy.{key}"
        if not name.startswith("policy.") or name == "policy.path":
            return False
        overrides[name.removeprefix("policy.")] = parse_value(value)
        return True

    return take


SUMMARY_BYTES, RECORD_BYTES = 4_000, 200  # summary.json, and a line of records.jsonl an episode (150 bytes measured)


def check_out_dir(out: Path, overwrite: bool, n_episodes: int) -> None:
    """Before any episode: never into a dataset, never over an earlier result without --overwrite, writable, with
    room for the result."""
    from vins_lerobot.eval.evaluate import EvalError

    if (out / "meta" / "info.json").is_file():
        raise EvalError(f"--output_dir {out} is a LeRobot dataset; write the evaluation elsewhere")
    here = os.path.abspath(os.getcwd())
    if os.path.commonpath([os.path.abspath(out), here]) == os.path.abspath(out):
        raise EvalError(f"--output_dir {out} holds the folder this command runs in, and a result is committed by"
                        " replacing its folder whole: name a subfolder (e.g. --output_dir eval)")
    earlier = [name for name in ("summary.json", "records.jsonl") if (out / name).exists()]
    if earlier and not overwrite:
        raise EvalError(f"--output_dir {out} holds an earlier result ({', '.join(earlier)}); pass --overwrite to replace it"
                        " or choose another --output_dir")
    from vins_lerobot.disk import unwritable

    reason = unwritable(out / "summary.json")
    if reason:
        raise EvalError(f"--output_dir {out} is not writable ({reason}); choose another --output_dir")
    from vins_lerobot.disk import NoSpace, check_space

    try:  # an empty probe file fits on a full disk: the result's own size must
        check_space(out, SUMMARY_BYTES + RECORD_BYTES * n_episodes, f"the result of {n_episodes} episodes", "--output_dir")
    except NoSpace as e:
        raise EvalError(str(e)) from None


def main(argv=None) -> int:
    from vins_lerobot.eval.evaluate import EvalError, EvalRequest, evaluate
    from vins_lerobot.eval.perturb import (
        DEFAULT_DURATION,
        DEFAULT_STEP,
        parse_perturbation,
    )
    from vins_lerobot.locks import Busy, taken_over
    from vins_lerobot.seeds import EVAL_SEED_STREAM, VALIDATION_SEED_STREAM

    @dataclass
    class EvaluateCommand:
        policy_path: Path | None = None  # a pretrained_model folder; --policy.<field>=<value> overrides its config
        expert: bool = False  # roll out the task's scripted expert instead (the reference row)
        # disturb every episode mid-course: gripper:M (a push of M metres over perturb_duration steps) or object:M
        # (the object moved M metres); 0 = none
        perturb: str | None = None
        perturb_step: int = DEFAULT_STEP  # the env step the perturbation starts at
        perturb_duration: int = DEFAULT_DURATION  # steps of the gripper push
        task: str | None = None  # a Fetch task or metaworld/<task> (default: the task of the policy's dataset)
        n_episodes: int = EvalRequest.n_episodes  # evaluation episodes
        oracle_model: bool = False  # vins: score candidates with the true simulator
        dataset_root: Path | None = None  # the demonstrations, for their seeds (default: the checkpoint's dataset)
        workers: int | None = None  # processes (default: every core)
        out: Path | None = None  # output folder (default: <policy.path>/../eval_<env>)
        validation: bool = False  # the validation seed stream (for tuning; the default stream is for reporting)
        overwrite: bool = False  # replace an earlier result in --output_dir
        progress: bool = True  # a progress bar (--no_progress: none)

    overrides: dict = {}
    a = parse_config(EvaluateCommand, argv, __doc__, extra=policy_override(overrides),
                     flags={"policy.path": "policy_path", "env": "task", "eval.n_episodes": "n_episodes",
                            "dataset.root": "dataset_root", "output_dir": "out"})
    if (a.policy_path is None) == (not a.expert):
        return refused("pass either --policy.path (a pretrained_model folder) or --expert")
    try:
        perturbation = parse_perturbation(a.perturb, a.perturb_step, a.perturb_duration) if a.perturb else None
    except ValueError as e:
        return refused(str(e))
    request = EvalRequest(policy_path=a.policy_path, task=a.task, n_episodes=a.n_episodes, oracle=a.oracle_model,
                          overrides=overrides, dataset_root=a.dataset_root, workers=a.workers, out_dir=a.out,
                          seed_stream=VALIDATION_SEED_STREAM if a.validation else EVAL_SEED_STREAM,
                          perturbation=perturbation, expert=a.expert)
    try:
        from vins_lerobot.eval.evaluate import resolve

        task, _, _ = resolve(request)
        if request.out_dir is None:
            name = f"eval_{task.name}{'_oracle' if a.oracle_model else ''}"
            if perturbation is not None:
                name += f"_{perturbation.kind}_{perturbation.magnitude:g}m_step{perturbation.step}"
            base = Path("outputs") / "expert" if a.expert else a.policy_path.parent
            request.out_dir = base / name
        if os.path.islink(request.out_dir):  # the folder it points to is the one written, and locked
            request.out_dir = request.out_dir.resolve()
        _committed.append(request.out_dir / "summary.json")
        from vins_lerobot.cli import writes_to

        writes_to(request.out_dir)
        with taken_over(request.out_dir, "--output_dir"):  # one evaluation a folder, held until its result is in
            check_out_dir(request.out_dir, a.overwrite, a.n_episodes)
            summary = evaluate(request, progress=a.progress)
    except (EvalError, ValueError, Busy) as e:
        return refused(str(e))
    if perturbation is not None:
        print(f"perturbation: {perturbation.label()}")
    lo, hi = summary["success_ci95"]
    flo, fhi = summary["final_success_ci95"]
    print(f"{summary['env_id']}, {summary['n_episodes']} episodes: success {summary['success_rate']:.1%}"
          f" (95% CI {lo:.1%}-{hi:.1%}) at any step, {summary['final_success_rate']:.1%} ({flo:.1%}-{fhi:.1%})"
          f" at the last; mean return {summary['mean_return']:.2f}; {summary['episodes_per_s']:.1f} episodes/s")
    print("outcomes: " + ", ".join(f"{k} {v}" for k, v in summary["outcomes"].items()))
    if not a.expert and not a.oracle_model:
        from vins_lerobot.checkpoints import policy_config

        config = policy_config(a.policy_path, request.overrides)
        if config.type == "vins":  # what the episodes above acted by
            acts = "the search" if config.searches else "BC's own action (pi_BC)"
            why = (config.search_reason or "no choice recorded, so it searches") if config.search == "auto" else "as set"
            print(f"vins acted by {acts} (search={config.search}: {why})")
    print(f"records: {request.out_dir / 'records.jsonl'}\nsummary: {request.out_dir / 'summary.json'}")
    return 0


_committed: list[Path] = []  # the file a commit writes last, once main knows it


if __name__ == "__main__":
    from vins_lerobot.cli import committed_or, run_cli

    sys.exit(run_cli(main, committed_or("no result was written", _committed)))
