"""Time the ``star`` command's start: ``star --help`` against a bare Python start.

Run: python benchmarks/cli_startup.py [--runs N]

Each command runs in a fresh interpreter (``python -m star_retarget ...``), as a user's
shell runs it; the median of N runs is printed. ``star --help`` imports no subcommand module
(torch alone takes a second or more), ``star inspect --help`` imports inspect's.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

COMMANDS = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "star --help": [sys.executable, "-m", "star_retarget", "--help"],
    "star inspect --help": [sys.executable, "-m", "star_retarget", "inspect", "--help"],
    "star retarget --help": [sys.executable, "-m", "star_retarget", "retarget", "--help"],
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="runs per command (default 5)")
    args = parser.parse_args()
    for label, command in COMMANDS.items():
        times = []
        for _ in range(args.runs):
            started = time.perf_counter()
            subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
            times.append(time.perf_counter() - started)
        print(f"{label:24} median {statistics.median(times):.3f} s, min {min(times):.3f} s")


if __name__ == "__main__":
    main()
