"""Fuzz every reader through ``star inspect --json``: the checks, a worker and a runner.

A case passes when ``star inspect --json FILE`` either exits 0 with one strict JSON object
on stdout (``json.loads`` rejecting NaN and Infinity) and no Python warning on stderr, or
exits 1 with at most two stderr lines, the error line naming the file. Anything else fails:
an internal error (exit 3), another exit code, a hang (``--timeout`` seconds of CPU time, or
ten times that in wall-clock time), a worker killed by a signal.

Cases run in-process in a persistent worker subprocess (``main([...])``, stdout and stderr
captured), which the runner watches: a hang or a crash costs one worker, which is restarted
(its whole process group is killed: FBX reads run in children of ufbx's fork server). The
worker's address space is capped (``_MEMORY_LIMIT``), so runaway allocation fails fast
instead of swapping the machine. A seeded subset of the cases (every ``cli_every``-th) also
runs through the real command, ``python -m star_retarget inspect --json FILE`` in a fresh
process: the same contract, no death by a signal, and the same exit status as in the worker.
The long job (documented in docs/robustness.md)::

    nice -n 19 python -m tests.fuzz.harness --cases 10000 --format bvh --seed 1

prints a summary per format (cases, exit 0 / exit 1, cases through the CLI, failures by
kind, cases per second) and every failing case as (format, seed, case, what mutated).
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
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from .mutators import FORMATS, fuzz_case, load_seeds

__all__ = ["CaseResult", "Worker", "check", "command", "run_cases"]

ROOT = Path(__file__).resolve().parents[2]
SHARED_DATA = ROOT.parent / "shared" / "data"
_MEMORY_LIMIT = 6 * 2**30  # bytes of address space per worker
HANG_S = 30.0
_START_S = 600.0  # seconds a worker may take to import everything
CLI_EVERY = 500  # every this many-th case also runs through the real command
_CLI_START_CPU_S = 60.0  # CPU seconds a fresh command may spend importing (torch, twice for FBX)


# What runs a case, by format: ``star inspect --json FILE`` for the motion and character
# readers; a joint map is read by inspecting a shared clip with it; a model file by a star
# retarget of 3 frames (--json: the summary on stdout); a train config by printing the config
# a run would use (--print-config: JSON on stdout, nothing trained).
_MAP_CLIP = "mocap/cmu/02_01.bvh"
_MODEL_CLIP = "mixamo/motions/r2et_demo/Ortiz/Angry.bvh.gz"
_MODEL_TARGET = "mixamo/characters/Castle_Guard.npz"


def command(fmt: str, path: Path) -> list[str]:
    """The ``star`` arguments of one case of ``fmt`` on the mutated file ``path``."""
    if fmt == "jointmap":
        return ["inspect", "--json", str(SHARED_DATA / _MAP_CLIP), "--joint-map", str(path)]
    if fmt == "config":
        return ["train", "--config", str(path), "--print-config"]
    if fmt == "model":
        clip, target = str(SHARED_DATA / _MODEL_CLIP), str(SHARED_DATA / _MODEL_TARGET)
        out = str(path.parent / "out.bvh")
        return ["retarget", clip, "--target", target, "--frames=0:3", "--method", "star",
                "--checkpoint", str(path), "--json", "-o", out]  # fmt: skip
    return ["inspect", "--json", str(path)]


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
    """Read one JSON list of ``star`` arguments per stdin line, run it in-process, answer one
    JSON line per case."""
    resource.setrlimit(resource.RLIMIT_AS, (_MEMORY_LIMIT, _MEMORY_LIMIT))
    import torch  # noqa: F401  (imported up front: a slow start is not a slow case)

    from star_retarget.cli import build_parser, main

    build_parser()  # imports every subcommand
    warnings.simplefilter("always")  # every warning shows, not only its first time
    sys.__stdout__.write("ready\n")
    sys.__stdout__.flush()
    for line in sys.stdin:
        argv = json.loads(line)
        out, err = io.StringIO(), io.StringIO()
        logging.root.handlers.clear()  # main's basicConfig then logs into this case's stderr
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(argv)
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
        self.process = subprocess.Popen(
            [sys.executable, "-m", "tests.fuzz.harness", "--worker"],
            cwd=ROOT,
            env=_env(),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            start_new_session=True,  # its own process group, killed whole on a hang
        )
        assert self.process.stdout is not None
        # Start-up (imports) can take long on a loaded machine; only cases are timed.
        ready, _, _ = select.select([self.process.stdout], [], [], _START_S)
        if not ready or self.process.stdout.readline() != "ready\n":
            raise RuntimeError("the fuzz worker did not start")

    def cpu_s(self) -> float:
        """CPU seconds of the worker and its descendants, running or finished (FBX's ufbx
        children of the fork server)."""
        return _tree_cpu_s(self.process.pid)

    def run(self, argv: list[str], timeout_s: float) -> tuple[int, str, str] | str:
        """(rc, stdout, stderr) of one case, or "hang" / "worker died" when the worker is lost.

        A hang is ``timeout_s`` of CPU time (an endless loop computes), or ten times that
        in wall-clock time, "stalled" (a read that blocks): on a loaded machine a normal case
        can take minutes of wall time at nice 19, so ``run_cases`` tries a stalled case again.
        """
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(json.dumps(argv) + "\n")
        self.process.stdin.flush()
        start_cpu, start_wall = self.cpu_s(), time.perf_counter()
        while not select.select([self.process.stdout], [], [], 1.0)[0]:
            cpu_s, wall_s = self.cpu_s() - start_cpu, time.perf_counter() - start_wall
            if cpu_s > timeout_s or wall_s > 10 * timeout_s:
                self.kill()
                kind = "hang" if cpu_s > timeout_s else "stalled"
                return f"{kind} ({cpu_s:.0f} s CPU, {wall_s:.0f} s wall)"
        line = self.process.stdout.readline()
        if not line:
            code = self.process.wait()
            self.kill()
            return f"worker died ({code})"
        answer = json.loads(line)
        return answer["rc"], answer["out"], answer["err"]

    def kill(self) -> None:
        """Kill the worker's process group (the worker, the fork server, their children)."""
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait()

    def close(self) -> None:
        if self.process.poll() is None:
            assert self.process.stdin is not None
            self.process.stdin.close()
            self.process.wait()


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(ROOT / "src"), OMP_NUM_THREADS="1")


def _tree_cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid``, its reaped children and its live
    descendants (0 for a process that is gone)."""
    total, stack = 0, [pid]
    while stack:
        pid = stack.pop()
        with contextlib.suppress(OSError):
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += sum(int(x) for x in fields[11:15])  # utime stime cutime cstime
            for task in Path(f"/proc/{pid}/task").iterdir():
                stack.extend(int(c) for c in (task / "children").read_text().split())
    return total / os.sysconf("SC_CLK_TCK")


def run_cli(argv: list[str], timeout_s: float = HANG_S) -> tuple[int, str, str] | str:
    """(rc, stdout, stderr) of ``star ARGV`` in a fresh process, or why it failed: death by
    a signal, or a hang. A hang is ``timeout_s`` CPU seconds of the process tree beyond
    ``_CLI_START_CPU_S`` (a fresh command first imports torch, and FBX's fork server
    again), or ``_START_S`` plus ten times ``timeout_s`` of wall time."""
    command = [sys.executable, "-m", "star_retarget", *argv]
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        process = subprocess.Popen(
            command, cwd=ROOT, env=_env(), stdout=out, stderr=err, start_new_session=True
        )
        start = time.perf_counter()
        cpu_s = 0.0
        while process.poll() is None:
            time.sleep(0.2)
            cpu_s = max(cpu_s, _tree_cpu_s(process.pid))
            if cpu_s > _CLI_START_CPU_S + timeout_s or (
                time.perf_counter() - start > _START_S + 10 * timeout_s
            ):
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.pid, signal.SIGKILL)
                process.wait()
                return f"hang through the CLI ({cpu_s:.0f} s CPU)"
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)  # a fork server left behind, if any
        if process.returncode < 0:
            return f"the CLI died by signal {-process.returncode}"
        out.seek(0)
        err.seek(0)
        return process.returncode, out.read(), err.read()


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
    cli: bool = False  # also run through the real command
    retried: bool = False  # stalled once (wall time, little CPU) and run again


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
    cli_every: int | None = CLI_EVERY,
    first: int = 0,
) -> list[CaseResult]:
    """Mutate and inspect ``num_cases`` files of format ``fmt``; one result per case.

    Failing cases are moved to ``keep`` (as ``FMT_CASE/``) when it is given, for replay.
    A given ``worker`` is used (and left running); else one is started and closed here.
    ``progress`` prints a line every 250 cases and each failure as it happens; ``budget_s``
    stops after that many seconds (the results say how many cases ran). Cases ``0,
    cli_every, 2 * cli_every, ...`` also run through the real command (``run_cli``; None:
    none do). ``first`` is the first case number (to continue an interrupted run).
    """
    start = time.perf_counter()
    seeds = load_seeds(SHARED_DATA, fmt)
    own = worker is None
    worker = Worker() if worker is None else worker
    results = []
    try:
        for case in range(first, first + num_cases):
            if budget_s is not None and time.perf_counter() - start > budget_s:
                break
            mutated = fuzz_case(fmt, seeds, seed, case)
            case_dir = folder / f"{fmt.replace('.', '_')}_{case}"
            case_dir.mkdir()
            path = case_dir / f"fuzz{mutated.suffix}"
            path.write_bytes(mutated.data)
            if mutated.sidecar is not None:
                (case_dir / mutated.sidecar[0]).write_bytes(mutated.sidecar[1])
            argv = command(fmt, path)
            outcome = worker.run(argv, timeout_s)
            retried = isinstance(outcome, str) and outcome.startswith("stalled")
            if retried:  # a starved machine, or a read that blocks: the second try tells
                worker.restart()
                outcome = worker.run(argv, timeout_s)
            if isinstance(outcome, str):
                if outcome.startswith("stalled"):  # on both tries: a read that blocks
                    outcome = f"hang: {outcome}, twice"
                results.append(CaseResult(fmt, seed, case, mutated.what, None, outcome, False,
                                          retried))  # fmt: skip
                worker.restart()
            else:
                rc, out, err = outcome
                failure = check(path, rc, out, err)
                through_cli = cli_every is not None and case % cli_every == 0
                if through_cli and failure is None:
                    failure = _cli_failure(path, argv, rc, timeout_s)
                results.append(
                    CaseResult(fmt, seed, case, mutated.what, rc, failure, through_cli, retried)
                )
            if progress and results[-1].failure is not None:
                r = results[-1]
                print(f"  FAIL {fmt} seed {seed} case {case}: {r.failure}  [{r.what}]", flush=True)
            if keep is not None and results[-1].failure is not None:
                keep.mkdir(parents=True, exist_ok=True)
                case_dir.rename(keep / case_dir.name)
                continue
            for file in case_dir.iterdir():
                file.unlink()
            case_dir.rmdir()
            if progress and (case + 1) % 250 == 0:
                bad = sum(r.failure is not None for r in results)
                rate = (case + 1 - first) / (time.perf_counter() - start)
                print(f"  {fmt}: {case + 1} cases, {bad} failures, {rate:.2f} cases/s", flush=True)
    finally:
        if own:
            worker.close()
    return results


def _cli_failure(path: Path, argv: list[str], worker_rc: int, timeout_s: float) -> str | None:
    """Why the real command fails the contract on ``path`` or disagrees with the worker."""
    outcome = run_cli(argv, timeout_s)
    if isinstance(outcome, str):
        return outcome
    rc, out, err = outcome
    if (failure := check(path, rc, out, err)) is not None:
        return f"through the CLI: {failure}"
    if rc != worker_rc:
        return f"the CLI exits {rc}, the worker's call {worker_rc}"
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--format", dest="formats", action="append", choices=FORMATS)
    parser.add_argument("--cases", type=int, default=100, help="cases per format")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--first", type=int, default=0, help="first case number (default 0)")
    parser.add_argument("--timeout", type=float, default=HANG_S, help="seconds = a hang")
    parser.add_argument("--keep", type=Path, help="move failing cases into this folder")
    parser.add_argument("--minutes", type=float, help="stop each format after this long")
    parser.add_argument(
        "--cli-every",
        type=int,
        default=CLI_EVERY,
        help=f"run every N-th case through the real command too (default {CLI_EVERY})",
    )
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
                cli_every=args.cli_every,
                first=args.first,
            )
        elapsed = time.perf_counter() - start
        codes = Counter(r.rc for r in results)
        bad = [r for r in results if r.failure is not None]
        kinds = Counter(_kind(r.failure) for r in bad)
        failed += len(bad)
        print(
            f"{fmt}: {len(results)} cases, exit 0: {codes[0]}, exit 1: {codes[1]},"
            f" through the CLI: {sum(r.cli for r in results)},"
            f" failures: {len(bad)} (internal errors {kinds['internal']}, hangs"
            f" {kinds['hang']}, signals {kinds['signal']}, other {kinds['other']});"
            f" stalled once and passed on a second try: {sum(r.retried for r in results)};"
            f" {elapsed:.0f} s, {len(results) / elapsed:.2f} cases/s",
            flush=True,
        )
        for r in bad:
            print(
                f"  FAIL {r.fmt} seed {r.seed} case {r.case}: {r.failure}  [{r.what}]", flush=True
            )
    return 1 if failed else 0


def _kind(failure: str | None) -> str:
    """A failure's kind for the summary: internal (exit 3), hang, signal or other."""
    text = failure or ""
    if "exit 3" in text or "escaped main" in text:
        return "internal"
    if "hang" in text:
        return "hang"
    if "signal" in text or "worker died" in text or "exit -" in text:
        return "signal"
    return "other"


if __name__ == "__main__":
    sys.exit(main())
