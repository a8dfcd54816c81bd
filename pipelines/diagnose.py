"""Diagnostics of a vins checkpoint on held-out expert transitions.

    python pipelines/make_demos.py --env push --n 50 --seed 999 --out datasets/fetch_push_heldout
    python pipelines/diagnose.py --policy.path=<vins pretrained_model> --dataset.root=datasets/fetch_push_heldout
"""

import argparse
import json
import sys
from pathlib import Path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy.path", dest="policy_path", type=Path, required=True)
    p.add_argument("--dataset.root", dest="dataset_root", type=Path, required=True)
    p.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    a = p.parse_args(argv)
    if not (a.policy_path / "model.safetensors").is_file():
        p.error(f"--policy.path={a.policy_path} is not a policy checkpoint")
    if not (a.dataset_root / "meta/info.json").is_file():
        p.error(f"--dataset.root={a.dataset_root} is not a LeRobot dataset; make one with pipelines/make_demos.py")
    from vins_lerobot.eval.diagnose import diagnose, format_report

    try:
        report = diagnose(a.policy_path, a.dataset_root)
    except ValueError as e:
        p.error(str(e))
    print(format_report(report))
    if a.json:
        a.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
