"""Time whole ``star retarget`` processes: ``--method star`` against ``--method copy``.

Run: python benchmarks/process_time.py [--checkpoint FILE] [--runs 3] [--frames 0:120]
     [--threads N]

The speed contract: a ``--method star`` process of a 120-frame clip costs at most 1.5 x a
``--method copy`` process (medians of 3 runs). Each run is a fresh interpreter
(``python -m star_retarget retarget ...``), timed by the wall clock, as a user's shell runs
it: a Mousey clip of the shared data onto Sporty_Granny, with Mousey as the source.

The shape-code cache (``retarget.shape_cache``) lives in a fresh temporary folder
(``STAR_CACHE_DIR``), so the first star run is cold: it encodes both characters and fills the
cache. Then ``--runs`` rounds run copy, star (warm: codes read from the cache) and star with
``STAR_NO_CACHE=1`` (every process encodes, as before the cache), interleaved so that a
change in the machine's load hits them alike. Timings on a loaded machine are noisy, and
star's are more so: with other work on every core, torch's OpenMP threads wait for each other
(measured: a 120-frame forward of the packaged model took 1.5 s on 2 threads and 0.06 s on 1,
on 2 cores busy with a training run). ``--threads N`` sets ``OMP_NUM_THREADS`` for every
process alike, to tell that apart from the method's own cost; by default it is left as is.
The table gives each process's wall clock (the contract's measure) and its CPU time (user +
system, of the process and its threads), which waiting for a busy core does not inflate.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
CLIP = DATA / "motions" / "r2et_demo" / "Mousey" / "Salsa Dancing.bvh.gz"
SOURCE = DATA / "characters" / "Mousey.npz"
TARGET = DATA / "characters" / "Sporty_Granny.npz"
CONTRACT = 1.5  # star / copy, medians


def _command(method: str, frames: str, output: Path, checkpoint: Path | None) -> list[str]:
    command = [sys.executable, "-m", "star_retarget", "retarget", str(CLIP)]
    command += ["--source", str(SOURCE), "--target", str(TARGET), "--frames", frames]
    command += ["--method", method, "-o", str(output), "-q"]
    if checkpoint is not None and method != "copy":
        command += ["--checkpoint", str(checkpoint)]
    return command


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(command: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall-clock and CPU (user + system) seconds of one process."""
    started, cpu = time.perf_counter(), _cpu_s()
    subprocess.run(command, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - started, _cpu_s() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, help="model file (default: the packaged one)")
    parser.add_argument("--runs", type=int, default=3, help="rounds after the cold run (3)")
    parser.add_argument("--frames", default="0:120", help="the clip's window (0:120)")
    parser.add_argument("--threads", type=int, help="OMP_NUM_THREADS of every process")
    args = parser.parse_args()
    if not CLIP.is_file():
        sys.exit(f"{CLIP} not found: the benchmark reads ../shared/data")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cached = {**os.environ, "STAR_CACHE_DIR": str(folder / "cache")}
        cached.pop("STAR_NO_CACHE", None)
        if args.threads is not None:
            cached["OMP_NUM_THREADS"] = str(args.threads)
        uncached = {**cached, "STAR_NO_CACHE": "1"}
        star = _command("star", args.frames, folder / "star.bvh", args.checkpoint)
        runs = {
            "copy": (_command("copy", args.frames, folder / "copy.bvh", None), cached),
            "star (warm cache)": (star, cached),
            "star (no cache)": (star, uncached),
        }
        _run(runs["copy"][0], cached)  # untimed: the OS file cache and .pyc files
        cold = _run(star, cached)  # fills the empty cache
        times: dict[str, list[tuple[float, float]]] = {label: [] for label in runs}
        for _ in range(args.runs):
            for label, (command, env) in runs.items():
                times[label].append(_run(command, env))
    _print_table(args, times, cold)


def _print_table(
    args: argparse.Namespace, times: dict[str, list[tuple[float, float]]], cold: tuple[float, float]
) -> None:
    """Medians of wall and CPU seconds per process, and the contract's ratio."""
    threads = "as set" if args.threads is None else str(args.threads)
    print(
        f"{args.frames} frames of {CLIP.parent.name}/{CLIP.name} onto {TARGET.stem}, "
        f"OMP_NUM_THREADS {threads}, medians of {args.runs}"
    )
    copy_wall, copy_cpu = (statistics.median(v) for v in zip(*times["copy"], strict=True))
    print(f"{'process':20} {'wall s':>7} {'min s':>7} {'x copy':>7} {'cpu s':>7} {'x copy':>7}")
    rows = {**times, "star (cold, 1 run)": [cold]}
    for label, values in rows.items():
        walls, cpus = zip(*values, strict=True)
        wall, cpu = statistics.median(walls), statistics.median(cpus)
        print(
            f"{label:20} {wall:7.3f} {min(walls):7.3f} {wall / copy_wall:7.2f} "
            f"{cpu:7.3f} {cpu / copy_cpu:7.2f}"
        )
    ratio = statistics.median(w for w, _ in times["star (warm cache)"]) / copy_wall
    verdict = "meets" if ratio <= CONTRACT else "misses"
    print(f"warm star / copy (wall) = {ratio:.2f}: {verdict} the {CONTRACT} x contract")


if __name__ == "__main__":
    main()
