"""Stock `lerobot-train` for bc and vins side by side on one dataset, with LeRobot's own timings.

    python benchmarks/stock_train.py [--dataset datasets/fetch_push_200] [--steps 60] [--repeats 2]

Rows, each run with the same flags (batch 256, --num_workers=0, --policy.device=cpu), interleaved so machine load
hits every row alike:
- bc and vins: LeRobot's `data_s` and `updt_s` per step (the averages of its log lines, the first one left out as
  warm-up), and their sum. Target: vins / bc <= 1.5.
- bc's `updt_s` while another process keeps a core busy, at the default settings (the policy sets one torch
  thread on the CPU) against `OMP_NUM_THREADS=1`, and against torch's own default (`--policy.cpu_threads=0`).
  Target: default / one thread <= 1.5.
- pipelines/train.py's seconds per step for the same two policies (its own "done: N steps in X s" line).
"""

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vins_lerobot.cli import ArgumentParser

LOG = re.compile(r"updt_s:([0-9.]+) data_s:([0-9.]+)")
DONE = re.compile(r"done: (\d+) steps in ([0-9.]+) s")
BIN = Path(sys.executable).parent


def environment(one_thread: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env["HF_HUB_OFFLINE"] = "1"
    if one_thread:
        env["OMP_NUM_THREADS"] = "1"
    return env


def stock(policy: str, root: Path, out: Path, steps: int, one_thread: bool = False, extra=()) -> dict:
    """LeRobot's mean data_s and updt_s over the log lines after the first, from one lerobot-train run."""
    cmd = [str(BIN / "lerobot-train"), f"--policy.type={policy}", f"--dataset.repo_id=local/{root.name}",
           f"--dataset.root={root}", f"--output_dir={out}", f"--steps={steps}", "--batch_size=256", "--eval_freq=0",
           "--num_workers=0", "--policy.device=cpu", "--wandb.enable=false", "--log_freq=10",
           "--save_checkpoint=false", *extra]
    run = subprocess.run(cmd, capture_output=True, text=True, env=environment(one_thread))
    if run.returncode != 0:
        sys.exit(f"error: lerobot-train --policy.type={policy} failed: {run.stderr.strip().splitlines()[-1]}")
    rows = [(float(u), float(d)) for u, d in LOG.findall(run.stdout + run.stderr)][1:]
    if not rows:
        sys.exit(f"error: lerobot-train logged fewer than 2 timing lines; raise --steps above {steps}")
    updt = sum(u for u, _ in rows) / len(rows)
    data = sum(d for _, d in rows) / len(rows)
    return {"updt_s": updt, "data_s": data, "step_s": updt + data}


def pipeline(policy: str, root: Path, out: Path, steps: int) -> float:
    """pipelines/train.py's seconds per update step (its own timing of the update loop)."""
    cmd = [sys.executable, "pipelines/train.py", f"--policy.type={policy}", f"--dataset.root={root}",
           f"--output_dir={out}", f"--steps={steps}", f"--save_freq={steps}", "--eval_freq=0"]
    run = subprocess.run(cmd, capture_output=True, text=True, env=environment(False))
    found = DONE.search(run.stdout + run.stderr)
    if run.returncode != 0 or not found:
        sys.exit(f"error: pipelines/train.py --policy.type={policy} failed: {(run.stderr or run.stdout)[-300:]}")
    return float(found.group(2)) / int(found.group(1))


def best(rows: list[dict]) -> dict:
    """The fastest repeat of each timing: load on a shared machine only ever adds time."""
    return {k: min(r[k] for r in rows) for k in rows[0]}


def main() -> None:
    p = ArgumentParser(description=__doc__)
    p.add_argument("--dataset", type=Path, default=Path("datasets/fetch_push_200"))
    p.add_argument("--steps", type=int, default=60, help="lerobot-train steps a run (logged every 10)")
    p.add_argument("--repeats", type=int, default=2)
    a = p.parse_args()
    if not (a.dataset / "meta/info.json").exists():
        sys.exit(f"error: no dataset at {a.dataset}; run `make demo` (or pipelines/make_demos.py) first")
    if a.steps < 30 or a.repeats < 1:
        sys.exit("error: --steps must be >= 30 (three log lines) and --repeats >= 1")
    root = a.dataset.resolve()
    runs: dict[str, list] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for r in range(a.repeats):
            for policy in ("bc", "vins"):
                runs.setdefault(policy, []).append(stock(policy, root, tmp / f"{policy}{r}", a.steps))
            busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])  # another process on a core
            try:
                time.sleep(0.5)
                for name, one, extra in (("bc busy default", False, ()), ("bc busy one thread", True, ()),
                                         ("bc busy torch threads", False, ("--policy.cpu_threads=0",))):
                    runs.setdefault(name, []).append(stock("bc", root, tmp / f"{name}{r}".replace(" ", "_"), a.steps,
                                                           one, extra))
            finally:
                busy.kill()
                busy.wait()
            for policy in ("bc", "vins"):
                runs.setdefault(f"{policy} pipeline", []).append(
                    {"step_s": pipeline(policy, root, tmp / f"p{policy}{r}", 20 * a.steps)})
    bc, vins = best(runs["bc"]), best(runs["vins"])
    busy_default, busy_one = best(runs["bc busy default"]), best(runs["bc busy one thread"])
    busy_torch = best(runs["bc busy torch threads"])
    ours = {k: best(runs[f"{k} pipeline"])["step_s"] for k in ("bc", "vins")}
    print(f"stock lerobot-train on {a.dataset.name}, batch 256, --num_workers=0, cpu; best of {a.repeats} runs of"
          f" {a.steps} steps (LeRobot's own data_s / updt_s, s a step):")
    for name, row in (("bc", bc), ("vins", vins)):
        print(f"  {name:5s} data_s {row['data_s']:.4f}  updt_s {row['updt_s']:.4f}  step {row['step_s']:.4f}"
              f"  pipelines/train.py {ours[name]:.4f} s a step ({row['step_s'] / ours[name]:.0f}x faster)")
    print(f"  vins / bc per step: {vins['step_s'] / bc['step_s']:.2f} (target <= 1.5)")
    print("bc's updt_s with another process busy on a core:")
    print(f"  default settings {busy_default['updt_s']:.4f}, OMP_NUM_THREADS=1 {busy_one['updt_s']:.4f},"
          f" torch's own threads (--policy.cpu_threads=0) {busy_torch['updt_s']:.4f}")
    print(f"  default / one thread: {busy_default['updt_s'] / busy_one['updt_s']:.2f} (target <= 1.5);"
          f" torch's own / one thread: {busy_torch['updt_s'] / busy_one['updt_s']:.1f}")


if __name__ == "__main__":
    main()
