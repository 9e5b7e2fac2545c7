"""``--method star --runtime onnxruntime``: the same Q_B as PyTorch on benchmark windows."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from star_retarget.geometry.representation import encode_motion
from star_retarget.geometry.windows import window_starts
from star_retarget.io import load_character, load_motion
from star_retarget.retarget import RetargetRequest, build_method, retarget, save_result
from star_retarget.retarget.api import target_offsets
from star_retarget.retarget.star import RUNTIMES

# Issue 37: onnxruntime's Q_B within 1e-5 of PyTorch's (max abs over quaternion components).
PARITY = 1e-5
WINDOW = 120  # Decision 12's benchmark windows


@pytest.fixture(scope="module")
def methods(tmp_path_factory) -> Iterator[dict]:
    """The packaged model built once per runtime (one ONNX export, about 10 s). Built before
    the per-test cache of conftest, so with a cache of its own, not the user's."""
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("STAR_CACHE_DIR", str(tmp_path_factory.mktemp("onnx_cache")))
        # The guard is the same Python on both runtimes: off, the test is the graph's alone.
        yield {
            runtime: build_method("star", options={"runtime": runtime, "guard": "false"})
            for runtime in RUNTIMES
        }


def _requests(pair, whole: bool = False) -> list[RetargetRequest]:
    """The pair's benchmark windows as requests, or its whole clip as one."""
    clip = encode_motion(load_motion(pair.source_motion))
    source = None if pair.source_character is None else load_character(pair.source_character)
    target = load_character(pair.target_character)
    windows = [clip] if whole else [clip.window(s, WINDOW) for s in window_starts(clip.num_frames)]
    return [RetargetRequest(w, source, target, target_offsets(w, target)) for w in windows]


def _largest_difference(methods: dict, request: RetargetRequest) -> float:
    q_torch, q_onnx = (methods[runtime](request) for runtime in RUNTIMES)
    assert q_torch.dtype == q_onnx.dtype == request.source.rotations.dtype
    return (q_torch - q_onnx).abs().max().item()


def test_onnxruntime_gives_pytorchs_q_b_on_real_windows(methods, thin_target_pair) -> None:
    windows = _requests(thin_target_pair)  # 313 frames: windows at 0, 120 and 193
    assert len(windows) == 3
    for request in windows:
        assert _largest_difference(methods, request) <= PARITY
    # The whole clip: two network passes of 240 frames, cross-faded.
    (whole,) = _requests(thin_target_pair, whole=True)
    assert _largest_difference(methods, whole) <= PARITY


def _bvh_motion_values(path: Path) -> np.ndarray:
    """The numbers of a BVH file's MOTION section: (frames, channels); degrees and cm."""
    text = path.read_text().split("MOTION", 1)[1].splitlines()
    rows = [line.split() for line in text if line.strip()][2:]  # after Frames:, Frame Time:
    return np.array(rows, dtype=np.float64)


@pytest.mark.slow
def test_onnxruntime_parity_on_every_benchmark_window(methods, shared_data) -> None:
    from star_retarget.bench.definition import DEFAULT_BENCHMARK, benchmark_pairs, load_benchmark

    pairs = [p for ps in benchmark_pairs(load_benchmark(DEFAULT_BENCHMARK), shared_data).values()
             for p in ps]  # fmt: skip
    windows, worst = 0, 0.0
    for pair in pairs:
        for request in _requests(pair):
            worst = max(worst, _largest_difference(methods, request))
            windows += 1
    assert windows > 1000  # 1319 windows of 400 pairs on the shared data
    assert worst <= PARITY, f"max |dQ_B| {worst:.2e} over {windows} windows"


@pytest.mark.slow
def test_bvh_outputs_agree_within_a_hundredth_of_a_degree(methods, shared_data, tmp_path) -> None:
    from star_retarget.bench.definition import DEFAULT_BENCHMARK, benchmark_pairs, load_benchmark

    subsets = benchmark_pairs(load_benchmark(DEFAULT_BENCHMARK), shared_data)
    for subset, pairs in subsets.items():
        pair = pairs[0]
        motion = load_motion(pair.source_motion)
        source = None if pair.source_character is None else load_character(pair.source_character)
        target = load_character(pair.target_character)
        values = []
        for runtime in RUNTIMES:
            result = retarget(motion, source, target, methods[runtime])
            path = save_result(result, target, tmp_path / f"{subset}_{runtime}.bvh")
            values.append(_bvh_motion_values(path))
        # Rotation channels in degrees, root positions in cm (equal: not the network's).
        assert np.abs(values[0] - values[1]).max() <= 0.01, subset
