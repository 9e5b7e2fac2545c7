"""Throughput of ``star retarget SRC_DIR`` with 1 and 2 jobs, and its memory over 1,000 clips.

A folder of ``--clips`` SAN clips (links to the shared files, in a temporary folder; never
committed) is retargeted onto ``--target`` by each method, once with ``--jobs 1`` and once
with ``--jobs 2``, each as a fresh ``star retarget`` process (start-up, torch's import and the
workers' spawn included, as a user pays them). Printed per run: wall time, clips/s and
frames/s over the wall time, and the steady rate (clips/s between the first and the last
manifest line, start-up excluded); then per method the ratio 2 jobs / 1 job of both (issue 18
asks for >= 1.7 on a 2-core machine for copy and optimize).

The memory run retargets ``--memory-clips`` items with Copy and 2 jobs (the clips reused:
the folder holds the same links several times over, in sub-folders), sampling the resident
memory of the batch's process and of each worker every 0.5 s: peak RSS of each, and the
batch's RSS when 10 % and 100 % of the items are done (flat memory: the same).

    nice -n 19 python benchmarks/batch_throughput.py                      # the issue's figures
    python benchmarks/batch_throughput.py --clips 4 --methods copy --memory-clips 20   # a check
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
SAN = DATA / "mixamo/motions/san"
CHARACTERS = DATA / "mixamo/characters"


def link_clips(folder: Path, num_items: int, num_clips: int) -> None:
    """``num_items`` links to the first ``num_clips`` SAN clips, ``num_clips`` per sub-folder."""
    clips = sorted(SAN.rglob("*.bvh.gz"))[:num_clips]
    if len(clips) < num_clips:
        raise SystemExit(f"{SAN}: {len(clips)} clips, {num_clips} asked for")
    for i in range(num_items):
        clip = clips[i % num_clips]
        path = folder / f"copy{i // num_clips:03d}" / clip.relative_to(SAN)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.symlink_to(clip)


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def _rss_mb(pid: int) -> float:
    try:
        pages = int(Path(f"/proc/{pid}/statm").read_text().split()[1])
    except (OSError, IndexError, ValueError):
        return 0.0
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _manifest_lines(out: Path) -> list[dict]:
    path = out / "manifest.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.endswith("}")]


def run_batch(
    src: Path, out: Path, target: Path, method: str, jobs: int, sample: bool = False
) -> dict[str, object]:
    """One ``star retarget`` process; wall time, rates and (``sample``) memory."""
    argv = [sys.executable, "-m", "star_retarget", "-q", "retarget", str(src), "--target",
            str(target), "-o", str(out), "--method", method, "--jobs", str(jobs)]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    start = time.perf_counter()
    process = subprocess.Popen(argv, env=env)
    peak_main = peak_worker = 0.0
    at_done: dict[int, float] = {}
    while process.poll() is None:
        if sample:
            main = _rss_mb(process.pid)
            peak_main = max(peak_main, main)
            for child in _children(process.pid):
                peak_worker = max(peak_worker, _rss_mb(child))
            at_done[len(_manifest_lines(out))] = main
        time.sleep(0.5)
    wall_s = time.perf_counter() - start
    if process.returncode not in (0, 1):  # 1: some clips failed (counted below)
        raise SystemExit(f"star retarget exited {process.returncode} ({method}, {jobs} jobs)")
    lines = _manifest_lines(out)
    done = [line for line in lines if line["error"] is None]
    times = sorted(datetime.datetime.fromisoformat(line["finished_at"]) for line in lines)
    span_s = (times[-1] - times[0]).total_seconds() if len(times) > 1 else 0.0
    return {
        "method": method,
        "jobs": jobs,
        "clips": len(done),
        "failed": len(lines) - len(done),
        "frames": sum(line["frames"] for line in done),
        "wall_s": wall_s,
        "steady_clips_s": (len(times) - 1) / span_s if span_s > 0 else float("nan"),
        "peak_main_mb": peak_main,
        "peak_worker_mb": peak_worker,
        "rss_by_done": at_done,
    }


def _rss_when(at_done: dict[int, float], count: int) -> tuple[int, float]:
    """(items done, the batch's RSS) at the first sample with ``count`` done, else the last."""
    samples = sorted(at_done.items())
    return next(((d, mb) for d, mb in samples if d >= count), samples[-1] if samples else (0, 0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", type=int, default=100, help="SAN clips per run (default 100)")
    parser.add_argument("--methods", default="copy,optimize,star", help="comma-separated")
    parser.add_argument("--target", default="Mousey", help="a character of the shared data")
    parser.add_argument("--memory-clips", type=int, default=1000, help="items of the memory run")
    args = parser.parse_args()
    target = CHARACTERS / f"{args.target}.npz"
    print(f"{args.clips} SAN clips onto {args.target}; {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f} at the start")  # fmt: skip
    print("| method | jobs | clips | frames | wall s | clips/s | frames/s | steady clips/s |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        link_clips(folder / "src", args.clips, args.clips)
        ratios = []
        for method in args.methods.split(","):
            runs = {}
            for jobs in (1, 2):
                r = run_batch(folder / "src", folder / f"out_{method}_{jobs}", target, method, jobs)
                runs[jobs] = r
                print(f"| {method} | {jobs} | {r['clips']} | {r['frames']} | {r['wall_s']:.1f} |"
                      f" {r['clips'] / r['wall_s']:.2f} | {r['frames'] / r['wall_s']:.0f} |"
                      f" {r['steady_clips_s']:.2f} |", flush=True)  # fmt: skip
            ratios.append((method, runs[1]["wall_s"] / runs[2]["wall_s"],
                           runs[2]["steady_clips_s"] / runs[1]["steady_clips_s"]))  # fmt: skip
        print("\n| method | 2 jobs / 1 job (wall) | 2 jobs / 1 job (steady) |")
        print("|---|---|---|")
        for method, wall, steady in ratios:
            print(f"| {method} | {wall:.2f} | {steady:.2f} |")
        if args.memory_clips:
            link_clips(folder / "many", args.memory_clips, args.clips)
            r = run_batch(folder / "many", folder / "out_many", target, "copy", 2, sample=True)
            n = r["clips"] + r["failed"]
            early, late = _rss_when(r["rss_by_done"], n // 10), _rss_when(r["rss_by_done"], n)
            print(f"\nmemory, copy, 2 jobs, {n} items ({r['wall_s']:.0f} s): peak RSS"
                  f" {r['peak_main_mb']:.0f} MB (batch process),"
                  f" {r['peak_worker_mb']:.0f} MB (largest worker); batch RSS"
                  f" {early[1]:.0f} MB with {early[0]} done,"
                  f" {late[1]:.0f} MB with {late[0]} done")  # fmt: skip


if __name__ == "__main__":
    main()
