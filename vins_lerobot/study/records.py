"""A job's evaluation records: every method built on its trained checkpoint, evaluated unperturbed and at its
perturbation points, with every episode's outcome kept for paired differences (as '0'/'1' strings, one
character an episode in evaluation-seed order)."""

from __future__ import annotations

import time
from pathlib import Path

from vins_lerobot.eval.rollout import episode_outcomes
from vins_lerobot.study.settings import (
    CURVE_METHODS,
    EXPERT,
    METAWORLD_EXTRA_METHODS,
    METAWORLD_PART,
    METHODS,
    PEER_METHODS,
    Profile,
)


def searched(result: dict) -> bool:
    """Whether a vins result's search=auto chose the search (None, a checkpoint from before the choice, searches)."""
    return result["search"]["search_chosen"] is not False


def ranking_percent(result: dict) -> float | None:
    """A vins result's V(M) ranking accuracy on held-out expert frames, % (None: not measured)."""
    return 100 * result["heldout_ranking"]["ranking_accuracy"] if "heldout_ranking" in result else None


def method_dir(method: str) -> str:
    return method.replace(" ", "_").replace("/", "")


def method_spec(method: str, part: str) -> tuple[str | None, dict, bool]:
    """(variant, eval-time overrides, oracle model) of a method in a part of the study: Meta-World's "VINS, search
    always on" is a variant trained to search, the tables' the default's checkpoint made to search (one name, two
    methods)."""
    table = {**METHODS, **PEER_METHODS, **(METAWORLD_EXTRA_METHODS if part == METAWORLD_PART else {})}
    return table.get(method, (None, {}, False))


def method_overrides(method: str, part: str, profile: Profile) -> dict:
    """The overrides a method is evaluated with, the profile's k for the oracle's candidates."""
    return {k: (profile.k_oracle if v == "K_ORACLE" else v) for k, v in method_spec(method, part)[1].items()}


def evaluate_methods(job, profile: Profile, checkpoint: Path | None, data: Path, run_dir: Path,
                     names: list[str]) -> tuple[dict, dict, dict]:
    """Evaluate the named methods of a job (unperturbed, and at its perturbation points): the summaries with
    every episode's outcome, the perturbed summaries, and the seconds spent on each."""
    from vins_lerobot.eval.evaluate import EvalRequest, evaluate_with_records
    from vins_lerobot.eval.perturb import Perturbation

    methods, perturbed = {}, {}
    seconds = {"evaluation": 0.0, "perturbation": 0.0}
    for method in names:
        oracle = method_spec(method, job.part)[2]
        overrides = method_overrides(method, job.part, profile)
        points = [None] + (job.perturbations() if method in CURVE_METHODS + [EXPERT, *PEER_METHODS] else [])
        for point in points:
            tic = time.perf_counter()
            perturbation = Perturbation(*point) if point else None
            out_dir = run_dir / "eval" / method_dir(method)
            if perturbation is not None:
                out_dir = out_dir.with_name(f"{out_dir.name}_{perturbation.kind}_{perturbation.magnitude:g}")
            summary, records = evaluate_with_records(EvalRequest(checkpoint, task=job.task, oracle=oracle, overrides=overrides, workers=1,
                                           n_episodes=(profile.oracle_trials if oracle else
                                                       profile.perturb_trials if perturbation else job.trials),
                                           dataset_root=data, out_dir=out_dir, perturbation=perturbation,
                                           expert=job.variant == "expert"), progress=False)
            summary["episodes"] = episode_outcomes(records)
            if perturbation is None:
                methods[method] = summary
            else:
                perturbed.setdefault(method, []).append(summary)
            seconds["perturbation" if perturbation else "evaluation"] += time.perf_counter() - tic
    return methods, perturbed, seconds
