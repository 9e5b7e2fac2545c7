"""Seconds per training step of the real ``star train`` loop: one process, or N under torchrun.

One process splits each of the network's many small operations over all cores, which wait
for each other at the end of every one; N processes of one thread each (DDP, ``torchrun
--nproc_per_node N``) split the batch instead, each running its share alone, and average only
the gradients (376,224 numbers). That is our reading of why N processes can be faster; on this
2-core CPU they took 0.78-0.91 x one process's time in every run with each process taking an
even share of the batch's L_lp items (docs/results/training.md). The two compute
the same step (the DDP test in ``tests/train`` compares them), so the faster is the one to use.

Runs the command below for one epoch (the `code` preset: batch 16 x 60 frames, Decision 4's
sample counts, 34 steps on the shared data) in each setting, and prints the median of the
``seconds`` column of log.csv (one step: network, L_all, backward, optimiser; the batch draw
before it takes 2 ms, ``benchmarks/train_speed.py``) after 3 warm-up steps:

    star train --config code --out TMP --set epochs=1 --set pct=random [--set matmul=M]
    torchrun --standalone --nproc_per_node N -m star_retarget train ...   (OMP_NUM_THREADS=1)

    python benchmarks/train_processes.py [--processes 2] [--matmul float32,bfloat16]
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
WARM_UP = 3


def _seconds_per_step(processes: int, matmul: str, out: Path) -> tuple[float, float]:
    """(median seconds per step, wall seconds of the whole command)."""
    train = ["-m", "star_retarget", "train", "--config", "code", "--out", str(out)]
    train += [f"--set={k}={v}" for k, v in (("data", DATA), ("epochs", 1), ("pct", "random"),
                                            ("val_every", 10**6), ("matmul", matmul))]  # fmt: skip
    env = dict(os.environ)
    if processes == 1:
        command = [sys.executable, *train]
        env["OMP_NUM_THREADS"] = str(os.cpu_count() or 1)  # the "1 x cores" of the table
    else:
        launch = ["-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={processes}"]
        command = [sys.executable, *launch, *train]
        env["OMP_NUM_THREADS"] = "1"
    started = time.perf_counter()
    subprocess.run(command, env=env, check=True, capture_output=True)
    wall = time.perf_counter() - started
    with open(out / "log.csv", newline="") as stream:
        seconds = [float(row["seconds"]) for row in csv.DictReader(stream)]
    return statistics.median(seconds[WARM_UP:]), wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--processes", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--matmul", default="float32,bfloat16", help="comma-separated")
    args = parser.parse_args()
    if not DATA.is_dir():
        sys.exit(f"{DATA}: shared data not found")
    settings = [(1, m) for m in args.matmul.split(",")]
    settings += [(args.processes, m) for m in args.matmul.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for processes, matmul in settings:
            out = Path(tmp) / f"{processes}_{matmul}"
            step, wall = _seconds_per_step(processes, matmul, out)
            rows.append((processes, matmul, step, wall))
            print(f"  {processes} process(es), {matmul}: {step:.3f} s per step ({wall:.0f} s wall)",
                  flush=True)  # fmt: skip
    base = rows[0][2]
    print(f"\nstar train, code preset, {os.cpu_count()} cores, median s per step after {WARM_UP}:")
    print(f"| processes x threads | matmul | s per step | / 1 process {rows[0][1]} |")
    print("|---|---|---|---|")
    for processes, matmul, step, _ in rows:
        layout = f"1 x {os.cpu_count()}" if processes == 1 else f"{processes} x 1 (torchrun)"
        print(f"| {layout} | {matmul} | {step:.3f} | {step / base:.2f} |")


if __name__ == "__main__":
    main()
