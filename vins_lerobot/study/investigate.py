"""The investigation behind the study: which VINS choices matter, measured on validation seeds.

Train-time variants retrain vins on one study dataset; eval-time variants (k, alpha) re-evaluate the
"defaults" train-time run, so they run after it. Every number here comes from the validation seed stream,
never the reporting one.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from vins_lerobot.atomic import write_json, write_text
from vins_lerobot.policies.presets import FETCH_VALUE_STATE_NAMES
from vins_lerobot.study.jobs import dataset_path, git_commit, train_policy
from vins_lerobot.study.markdown import markdown_table
from vins_lerobot.study.settings import Profile

GRIPPER_AND_OBJECT = ["grip_pos_x", "grip_pos_y", "grip_pos_z", "object_pos_x", "object_pos_y", "object_pos_z"]
DEFAULTS = "defaults (k 200, alpha 0.1)"
# name -> VinsConfig fields (train time)
TRAIN_VARIANTS = {
    DEFAULTS: {},
    "lambda 2": {"ns_lambda": 2.0},
    "lambda 20": {"ns_lambda": 20.0},
    "sigma 0.25": {"perturb_sigma": 0.25},
    "sigma 1.0": {"perturb_sigma": 1.0},
    "perturb gripper and object": {"perturb_state_names": GRIPPER_AND_OBJECT},
    "mu 0.3": {"ns_mu": 0.3},
    "mu 3": {"ns_mu": 3.0},
    "no return regression of V (clipped targets only)": {"mc_value_weight": 0.0},
    "NS anchored to the Monte-Carlo return": {"ns_anchor": "mc_return"},
    "the paper-literal value function (no clipping, no return regression)": {"clip_targets": False,
                                                                             "mc_value_weight": 0.0},
    "lambda 30, gripper and object": {"ns_lambda": 30.0, "perturb_state_names": GRIPPER_AND_OBJECT},
    "interpolation augmentation": {"interpolate_states": True},
    "V on the full state": {"value_state_names": ["ALL"]},
    "M trained on V's dims only": {"model_state_names": list(FETCH_VALUE_STATE_NAMES)},
}  # "no negative sampling" is the study's own vins_no_ns run
# name -> eval-time overrides on the study's default vins checkpoints
EVAL_VARIANTS = {
    "k 1 (the BC prior alone)": {"n_candidates": 1},
    "k 50": {"n_candidates": 50},
    "k 500": {"n_candidates": 500},
    "alpha 0.05": {"alpha": 0.05},
    "alpha 0.2": {"alpha": 0.2},
}


@dataclass(frozen=True)
class ProbeJob:
    kind: str  # "train" or "eval"
    name: str
    dataset: str  # e.g. push_100_clean
    seed: int
    root: str
    trials: int
    profile: dict = field(hash=False, compare=False, default_factory=dict)

    @property
    def result_path(self) -> Path:
        return Path(self.root) / "investigation" / self.dataset / self.kind / slug(self.name) / f"seed{self.seed}.json"


def slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name)


def run_dir_of(root, dataset: str, name: str, seed: int) -> Path:
    return Path(root) / "investigation_runs" / dataset / slug(name) / f"seed{seed}"


def run_probe(job: ProbeJob) -> dict:
    from vins_lerobot.eval.evaluate import EvalRequest, evaluate
    from vins_lerobot.seeds import VALIDATION_SEED_STREAM

    task, n, regime = job.dataset.split("_")
    if job.kind == "train":
        fields = dict(TRAIN_VARIANTS[job.name])
        if fields.get("value_state_names") == ["ALL"]:
            from vins_lerobot.envs.fetch import get_task

            fields["value_state_names"] = list(get_task(task).state_names)
        run_dir = run_dir_of(job.root, job.dataset, job.name, job.seed)
        train_policy(dataset_path(Path(job.root), task, int(n), regime), run_dir, "vins", fields, Profile(**job.profile),
                     job.seed)
        checkpoint, overrides = run_dir / "checkpoints/last/pretrained_model", {}
    else:
        checkpoint = run_dir_of(job.root, job.dataset, DEFAULTS, job.seed) / "checkpoints/last/pretrained_model"
        if not checkpoint.is_dir():
            raise FileNotFoundError(f"{checkpoint} is missing: the {DEFAULTS!r} train-time probe makes it")
        overrides = EVAL_VARIANTS[job.name]
    summary = evaluate(EvalRequest(checkpoint, task=task, n_episodes=job.trials, overrides=overrides, workers=1,
                                   seed_stream=VALIDATION_SEED_STREAM), progress=False)
    result = {"job": {k: v for k, v in asdict(job).items() if k != "root"}, "commit": git_commit(), "summary": summary}
    write_json(job.result_path, result)
    return result


def plan_probes(root: Path, datasets: list[str], seeds: int, trials: int, profile: Profile) -> list[list[ProbeJob]]:
    """Two phases: the train-time probes, then the eval-time ones on the "defaults" checkpoints."""
    phases = []
    for kind, names in (("train", TRAIN_VARIANTS), ("eval", EVAL_VARIANTS)):
        phases.append([ProbeJob(kind, name, dataset, seed, str(root), trials, asdict(profile))
                       for dataset in datasets for seed in range(seeds) for name in names])
    return phases


def write_report(root: Path, out: Path, meta: str) -> Path:
    import numpy as np

    rows: dict = {}
    commits: set = set()
    for path in sorted((Path(root) / "investigation").glob("*/*/*/seed*.json")):
        r = json.loads(path.read_text())
        job = r["job"]
        commits.add(r.get("commit", "unrecorded"))
        rows.setdefault((job["dataset"], job["kind"], job["name"]), {})[job["seed"]] = (
            r["summary"]["success_rate"], r["summary"]["outcomes"])
    order = [("train", n) for n in TRAIN_VARIANTS] + [("eval", n) for n in EVAL_VARIANTS]
    lines = ["# Investigation: which VINS choices matter", "",
             f"Validation seeds (never the reporting ones); success % at any step, mean ± std over training seeds,"
             f" and the paired difference to the defaults run of the same seed; probes measured at git commit"
             f"{'s' if len(commits) > 1 else ''} {', '.join(sorted(commits))}; {meta}.", ""]
    for dataset in sorted({k[0] for k in rows}):
        lines += [f"## {dataset}", ""]
        table = []
        defaults = rows.get((dataset, "train", DEFAULTS), {})
        for kind, name in order:
            by_seed = rows.get((dataset, kind, name))
            if not by_seed:
                continue
            rates = 100 * np.array([v[0] for v in by_seed.values()])
            paired = [100 * (v[0] - defaults[s][0]) for s, v in by_seed.items() if s in defaults]
            outcome = {k: sum(v[1][k] for v in by_seed.values())
                       for k in ("never_moved_object", "moved_not_to_goal", "knocked_off_table")}
            std = rates.std(ddof=1) if len(rates) > 1 else 0.0
            delta = f"{np.mean(paired):+.1f}" if paired and name != DEFAULTS else ""
            table.append([name, kind, f"{rates.mean():.1f} ± {std:.1f}", delta, str(len(rates)),
                          *(str(outcome[k]) for k in ("never_moved_object", "moved_not_to_goal", "knocked_off_table"))])
        lines += markdown_table(["variant", "kind", "success %", "vs defaults", "seeds", "never moved",
                                 "moved, not to goal", "knocked off"], table) + [""]
    path = Path(out) / "investigation.md"
    write_text(path, "\n".join(lines))
    return path
