"""run_pairs: worker processes give the in-process results, in order; errors come back."""

from __future__ import annotations

import functools
import logging
import multiprocessing.pool
from pathlib import Path

import numpy as np
import pytest
import torch

from star_retarget.bench import Pair, Runner, run_pairs
from star_retarget.errors import StarError, StarInputError

CLIP = "Injured Walk Left Turn"  # 121 frames on every SAN rig: two windows


def _pairs(data: Path) -> list[Pair]:
    mixamo = data / "mixamo"

    def pair(source_rig: str, target: str, gt_rig: str | None) -> Pair:
        return Pair(
            "test",
            mixamo / "motions/san" / source_rig / f"{CLIP}.bvh.gz",
            None,
            mixamo / f"characters/{target}.npz",
            None if gt_rig is None else mixamo / "motions/san" / gt_rig / f"{CLIP}.bvh.gz",
        )

    # Three tasks: two pairs share Kaya's GT clip (one task), two other targets.
    return [
        pair("Aj", "Kaya", "Kaya"),
        pair("Aj", "Castle_Guard", None),
        pair("BigVegas", "Kaya", "Kaya"),
        pair("Kaya", "AJ", "Aj"),
    ]


def test_workers_reproduce_the_in_process_results_in_order(shared_data: Path, caplog) -> None:
    caplog.set_level(logging.INFO, "star_retarget.data.progress")
    pairs = _pairs(shared_data)
    make_runner = functools.partial(Runner, ["gt", "copy"], fps=60.0)
    # Workers run one torch thread; so does the reference here, because a float64 mean over
    # 2 threads sums in another order (MSE then differs in the 11th digit).
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        alone = run_pairs(pairs, make_runner, workers=1, progress=False)
    finally:
        torch.set_num_threads(threads)
    pooled = run_pairs(pairs, make_runner, workers=2)
    assert [r.pair for r in pooled] == pairs
    # Off a terminal (pytest's stderr) the progress is lines; the last is the whole run's.
    assert caplog.records[-1].getMessage().startswith("evaluate: pair 4/4 (100.0 %), ")
    numbers = ("start", "mse", "mse_lc", "mse_sq", "pen")
    for a, b in zip(alone, pooled, strict=True):
        assert a.methods.keys() == b.methods.keys()
        for name in a.methods:
            for wa, wb in zip(a.methods[name], b.methods[name], strict=True):
                assert [getattr(wa, n) for n in numbers] == [getattr(wb, n) for n in numbers]
                np.testing.assert_array_equal(wa.pen_per_frame, wb.pen_per_frame)
                np.testing.assert_array_equal(wa.curv_joints, wb.curv_joints)
    assert any(w.pen > 0 for r in pooled for w in r.methods["copy"])


@pytest.mark.parametrize("problem", ["truncated", "missing"])
def test_a_bad_file_in_a_worker_raises_its_error_here(
    shared_data: Path, tmp_path: Path, problem: str
) -> None:
    bad = tmp_path / "clip.bvh"
    if problem == "truncated":
        bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    pairs = _pairs(shared_data)[:2]
    pairs.append(Pair("test", bad, None, pairs[0].target_character, None))
    with pytest.raises(StarInputError) as caught:
        run_pairs(pairs, functools.partial(Runner, ["copy"]), workers=2, progress=False)
    assert caught.value.path == bad


def test_a_bad_runner_configuration_fails_before_any_worker_starts(shared_data: Path) -> None:
    with pytest.raises(StarError, match="unknown method 'nope'"):
        run_pairs(_pairs(shared_data), functools.partial(Runner, ["nope"]), workers=2)


def test_workers_read_fbx_clips(shared_data: Path) -> None:
    # The FBX reader parses in a child process, which a Pool's daemonic worker may not start.
    pytest.importorskip("ufbx")
    clips = shared_data / "mixamo/fbx/clips/Ortiz"
    target = shared_data / "mixamo/characters/Mousey.npz"
    pairs = [Pair("test", clips / f"{name}.fbx", None, target, None)
             for name in ("Situp To Idle", "Removing Driver")]  # fmt: skip
    results = run_pairs(pairs, functools.partial(Runner, ["copy"], pen=False), workers=2,
                        progress=False)  # fmt: skip
    assert [r.pair for r in results] == pairs
    assert all(r.methods["copy"] for r in results)


def test_workers_exit_on_their_own_before_the_pool_ends(
    shared_data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A worker terminated at the end (a Pool's with-block) leaves its semaphores registered:
    # tqdm's lock, made by the optimize method's progress bar. Python's resource tracker then
    # warned of "leaked semaphore objects" at exit, in about 2 of 3 runs.
    exit_codes = []
    terminate = multiprocessing.pool.Pool.terminate

    def record(self: multiprocessing.pool.Pool) -> None:
        exit_codes.extend(process.exitcode for process in self._pool)
        terminate(self)

    monkeypatch.setattr(multiprocessing.pool.Pool, "terminate", record)
    make_runner = functools.partial(Runner, ["copy"], pen=False)
    run_pairs(_pairs(shared_data)[:2], make_runner, workers=2, progress=False)
    assert exit_codes == [0, 0]
