"""Fuzz every reader through ``star inspect --json``: the checks, a worker and a runner.

A case passes when ``star inspect --json FILE`` either exits 0 with one strict JSON object
on stdout (``json.loads`` rejecting NaN and Infinity) and no Python warning on stderr, or
exits 1 with at most two stderr lines, the error line naming the file. Anything else fails:
an internal error (exit 3), another exit code, a hang (``--timeout`` seconds of CPU time, or
ten times that in wall-clock time), a worker killed by a signal.

Cases run in-process in a worker subprocess (``main([...])``, stdout and stderr captured),
which the runner watches: a hang or a crash costs one worker, which is restarted. The worker's
address space is capped (``_MEMORY_LIMIT``), so runaway allocation fails fast instead of
swapping the machine. The long job (documented in README.md)::

    nice -n 19 python -m tests.fuzz.harness --cases 10000 --format bvh --seed 1

prints a summary per format and every failing case as (format, seed, case, what mutated).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import os
import resource
import select
import subprocess
import sys
import tempfile
import time
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .mutators import FORMATS, load_seeds, mutate

__all__ = ["CaseResult", "Worker", "check", "run_cases"]

ROOT = Path(__file__).resolve().parents[2]
SHARED_DATA = ROOT.parent / "shared" / "data"
_MEMORY_LIMIT = 6 * 2**30  # bytes of address space per worker
HANG_S = 30.0
_START_S = 600.0  # seconds a worker may take to import everything


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-standard JSON constant {name}")


def check(path: Path, rc: int, out: str, err: str) -> str | None:
    """Why one ``star inspect --json`` run fails the contract, or None when it passes."""
    lines = err.splitlines()
    if rc == 0:
        try:
            report = json.loads(out, parse_constant=_reject_constant)
        except ValueError as error:
            return f"exit 0 without strict JSON: {error}"
        if not isinstance(report, dict):
            return "exit 0 and the JSON is not an object"
        if "Warning" in err or "Traceback" in err:
            return f"exit 0 with a warning on stderr: {lines[:2]}"
        return None
    if rc == 1:
        if len(lines) > 2:
            return f"exit 1 with {len(lines)} stderr lines: {lines[:3]}"
        if not any(line.startswith("star: error: ") and str(path) in line for line in lines):
            return f"exit 1 and no error line names the file: {lines}"
        return None
    return f"exit {rc}: {lines[-1] if lines else '(no stderr)'}"


# ----------------------------------------------------------------------------- the worker


def _worker() -> None:
    """Read one path per stdin line, inspect it in-process, answer one JSON line per path."""
    resource.setrlimit(resource.RLIMIT_AS, (_MEMORY_LIMIT, _MEMORY_LIMIT))
    import torch  # noqa: F401  (imported up front: a slow start is not a slow case)

    from star_retarget.cli import build_parser, main

    build_parser()  # imports every subcommand
    warnings.simplefilter("always")  # every warning shows, not only its first time
    sys.__stdout__.write("ready\n")
    sys.__stdout__.flush()
    for line in sys.stdin:
        path = line.rstrip("\n")
        out, err = io.StringIO(), io.StringIO()
        logging.root.handlers.clear()  # main's basicConfig then logs into this case's stderr
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(["inspect", "--json", path])
            except SystemExit as exit_:
                rc = exit_.code if isinstance(exit_.code, int) else 2
            except BaseException as error:  # reported as the case's failure, not the worker's
                rc = -1
                print(f"escaped main: {type(error).__name__}: {error}", file=sys.stderr)
        answer = {"rc": rc, "out": out.getvalue(), "err": err.getvalue()}
        sys.__stdout__.write(json.dumps(answer) + "\n")
        sys.__stdout__.flush()


class Worker:
    """A worker subprocess that inspects one path per request (restarted when lost)."""

    def __init__(self) -> None:
        self.restart()

    def restart(self) -> None:
        env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), OMP_NUM_THREADS="1")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "tests.fuzz.harness", "--worker"],
            cwd=ROOT,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        assert self.process.stdout is not None
        # Start-up (imports) can take long on a loaded machine; only cases are timed.
        ready, _, _ = select.select([self.process.stdout], [], [], _START_S)
        if not ready or self.process.stdout.readline() != "ready\n":
            raise RuntimeError("the fuzz worker did not start")

    def cpu_s(self) -> float:
        """CPU seconds of the worker and its finished children (FBX's ufbx processes)."""
        fields = Path(f"/proc/{self.process.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return sum(int(x) for x in fields[11:15]) / os.sysconf("SC_CLK_TCK")

    def run(self, path: Path, timeout_s: float) -> tuple[int, str, str] | str:
        """(rc, stdout, stderr) of one case, or "hang" / "worker died" when the worker is lost.

        A hang is ``timeout_s`` of CPU time (an endless loop computes), or ten times that
        in wall-clock time (a read that blocks): on a loaded machine a normal case can take
        minutes of wall time at nice 19.
        """
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(f"{path}\n")
        self.process.stdin.flush()
        start_cpu, start_wall = self.cpu_s(), time.perf_counter()
        while not select.select([self.process.stdout], [], [], 1.0)[0]:
            cpu_s, wall_s = self.cpu_s() - start_cpu, time.perf_counter() - start_wall
            if cpu_s > timeout_s or wall_s > 10 * timeout_s:
                self.process.kill()
                self.process.wait()
                return f"hang ({cpu_s:.0f} s CPU, {wall_s:.0f} s wall)"
        line = self.process.stdout.readline()
        if not line:
            return f"worker died ({self.process.wait()})"
        answer = json.loads(line)
        return answer["rc"], answer["out"], answer["err"]

    def close(self) -> None:
        if self.process.poll() is None:
            assert self.process.stdin is not None
            self.process.stdin.close()
            self.process.wait()


# ----------------------------------------------------------------------------- the runner


@dataclass(frozen=True)
class CaseResult:
    """One fuzz case: where it came from, what it did, and why it failed (None: passed)."""

    fmt: str
    seed: int
    case: int
    what: str
    rc: int | None
    failure: str | None


def run_cases(
    fmt: str,
    num_cases: int,
    seed: int,
    folder: Path,
    timeout_s: float = HANG_S,
    keep: Path | None = None,
    worker: Worker | None = None,
    progress: bool = False,
    budget_s: float | None = None,
) -> list[CaseResult]:
    """Mutate and inspect ``num_cases`` files of format ``fmt``; one result per case.

    Failing cases are moved to ``keep`` (as ``FMT_CASE/``) when it is given, for replay.
    A given ``worker`` is used (and left running); else one is started and closed here.
    ``progress`` prints a line every 1000 cases; ``budget_s`` stops after that many seconds
    (the results say how many cases ran).
    """
    start = time.perf_counter()
    seeds = load_seeds(SHARED_DATA, fmt)
    own = worker is None
    worker = Worker() if worker is None else worker
    results = []
    try:
        for case in range(num_cases):
            if budget_s is not None and time.perf_counter() - start > budget_s:
                break
            rng = np.random.default_rng([seed, FORMATS.index(fmt), case])
            mutated = mutate(fmt, seeds, rng)
            case_dir = folder / f"{fmt.replace('.', '_')}_{case}"
            case_dir.mkdir()
            path = case_dir / f"fuzz{mutated.suffix}"
            path.write_bytes(mutated.data)
            if mutated.sidecar is not None:
                (case_dir / mutated.sidecar[0]).write_bytes(mutated.sidecar[1])
            outcome = worker.run(path, timeout_s)
            if isinstance(outcome, str):
                results.append(CaseResult(fmt, seed, case, mutated.what, None, outcome))
                worker.restart()
            else:
                rc, out, err = outcome
                failure = check(path, rc, out, err)
                results.append(CaseResult(fmt, seed, case, mutated.what, rc, failure))
            if keep is not None and results[-1].failure is not None:
                keep.mkdir(parents=True, exist_ok=True)
                case_dir.rename(keep / case_dir.name)
                continue
            for file in case_dir.iterdir():
                file.unlink()
            case_dir.rmdir()
            if progress and (case + 1) % 1000 == 0:
                bad = sum(r.failure is not None for r in results)
                print(f"  {fmt}: {case + 1} cases, {bad} failures", flush=True)
    finally:
        if own:
            worker.close()
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--format", dest="formats", action="append", choices=FORMATS)
    parser.add_argument("--cases", type=int, default=100, help="cases per format")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=HANG_S, help="seconds = a hang")
    parser.add_argument("--keep", type=Path, help="move failing cases into this folder")
    parser.add_argument("--minutes", type=float, help="stop each format after this long")
    args = parser.parse_args(argv)
    if args.worker:
        _worker()
        return 0
    failed = 0
    for fmt in args.formats or FORMATS:
        start = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="star-fuzz-") as folder:
            results = run_cases(
                fmt,
                args.cases,
                args.seed,
                Path(folder),
                args.timeout,
                args.keep,
                progress=True,
                budget_s=None if args.minutes is None else 60 * args.minutes,
            )
        codes = Counter(r.rc for r in results)
        bad = [r for r in results if r.failure is not None]
        failed += len(bad)
        print(
            f"{fmt}: {len(results)} cases, exit 0: {codes[0]}, exit 1: {codes[1]},"
            f" failures: {len(bad)} ({time.perf_counter() - start:.0f} s)",
            flush=True,
        )
        for r in bad:
            print(
                f"  FAIL {r.fmt} seed {r.seed} case {r.case}: {r.failure}  [{r.what}]", flush=True
            )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
