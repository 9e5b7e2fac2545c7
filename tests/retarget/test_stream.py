"""``retarget.Stream``: frame by frame, a fixed latency, close to offline ``star``."""

from __future__ import annotations

import pytest
import torch

from star_retarget.core import LIMB_JOINTS
from star_retarget.errors import StarError
from star_retarget.geometry.representation import encode_motion
from star_retarget.io import load_character, load_motion
from star_retarget.retarget import RetargetRequest, Stream, build_method
from star_retarget.retarget.api import target_offsets

# The tolerance docs/onnx.md states for the default window and latency, after the window
# fills: limb rotations within MAX_DEG of offline, MEAN_DEG on average over a clip
# (benchmarks/stream_speed.py on 20 clips with star_v3: max 3.17, mean 0.33).
MAX_DEG, MEAN_DEG = 5.0, 0.5


def _limb_angles_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    limbs = list(LIMB_JOINTS)
    dot = (a[:, limbs] * b[:, limbs]).sum(-1).abs().clamp(max=1.0)
    return torch.rad2deg(2.0 * torch.acos(dot))


def test_a_streamed_clip_is_offline_star_within_the_stated_tolerance(thin_target_pair) -> None:
    clip = encode_motion(load_motion(thin_target_pair.source_motion))  # 313 frames
    source = load_character(thin_target_pair.source_character)
    target = load_character(thin_target_pair.target_character)
    offline = build_method("star", None, {"guard": "false"})(  # a stream has no pass to guard
        RetargetRequest(clip, source, target, target_offsets(clip, target))
    )
    stream = Stream(source, target)
    assert (stream.window_frames, stream.latency_frames) == (240, 24)
    assert stream.latency_s(60.0) == pytest.approx(0.4)
    answers = [stream.push(frame) for frame in clip.rotations]
    assert all(a is None for a in answers[:24]) and all(a is not None for a in answers[24:])
    streamed = torch.cat([torch.stack(answers[24:]), stream.flush().to(clip.rotations)])
    assert streamed.shape == offline.shape and streamed.dtype == torch.float64
    others = [j for j in range(22) if j not in LIMB_JOINTS]
    torch.testing.assert_close(streamed[:, others], clip.rotations[:, others], atol=1e-7, rtol=0)
    filled = _limb_angles_deg(streamed[240 - 24 - 1 :], offline[240 - 24 - 1 :])
    assert filled.max() <= MAX_DEG and filled.mean() <= MEAN_DEG


def test_stream_errors_are_one_line(thin_target_pair) -> None:
    target = load_character(thin_target_pair.target_character)
    with pytest.raises(StarError, match="Stream: need window_frames >= 1"):
        Stream(None, target, window_frames=10, latency_frames=10)
    stream = Stream(None, target, window_frames=10, latency_frames=2)
    with pytest.raises(StarError, match=r"Stream.push: q_a must be \(22, 4\)"):
        stream.push(torch.zeros(22, 3))
