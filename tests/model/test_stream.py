"""``SlidingStar``: frame by frame, exactly ``StarNet`` on each frame's window."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from star_retarget.model import ModelConfig, StarNet
from star_retarget.model.stream import SlidingStar

# A small network of the same blocks: the test checks the bookkeeping, not the sizes.
SMALL = ModelConfig(token_channels=16, hidden_channels=16, embed_channels=8, shape_feature_dim=256)


@pytest.fixture(scope="module")
def net() -> StarNet:
    torch.manual_seed(0)
    return StarNet(SMALL).eval()


def _clip(num_frames: int, seed: int) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    return torch.nn.functional.normalize(
        torch.randn(num_frames, 22, 4, generator=generator), dim=-1
    )


def _streamed(sliding: SlidingStar, q_a: torch.Tensor) -> torch.Tensor:
    out = [q_b for frame in q_a if (q_b := sliding.push(frame)) is not None]
    tail = sliding.flush()
    return torch.cat([torch.stack(out), tail]) if out else tail


@pytest.mark.parametrize(
    ("num_frames", "window", "latency"), [(24, 10, 4), (24, 10, 0), (7, 10, 4)]
)
def test_each_frame_is_the_network_on_its_window(net, num_frames, window, latency) -> None:
    q_a, codes = (
        _clip(num_frames, 1),
        torch.randn(2, 256, generator=torch.Generator().manual_seed(2)),
    )
    streamed = _streamed(SlidingStar(net, codes[0], codes[1], window, latency), q_a)
    assert streamed.shape == (num_frames, 22, 4)
    with torch.no_grad():
        for s in range(num_frames):
            stop = min(s + latency + 1, num_frames)  # the frames that had arrived
            start = max(stop - window, 0)
            expected = net(q_a[None, start:stop], codes[:1], codes[1:])[0, s - start]
            # float32 rounding: one frame at a time against a batch of frames.
            torch.testing.assert_close(streamed[s], expected, atol=2e-6, rtol=0)


def test_a_correction_scale_is_the_networks_correction_slerped_past_q_a(net) -> None:
    from star_retarget.geometry.quat import quat_slerp

    q_a, codes = _clip(12, 4), torch.randn(2, 256, generator=torch.Generator().manual_seed(5))
    plain = _streamed(SlidingStar(net, codes[0], codes[1], 12, 11), q_a)
    scaled = _streamed(SlidingStar(net, codes[0], codes[1], 12, 11, correction_scale=1.6), q_a)
    # Q_A ⊗ ΔQ^1.6 two ways: the exponent on the residual, a slerp of Q_B from Q_A (offline).
    torch.testing.assert_close(scaled, quat_slerp(q_a, plain, 1.6), atol=2e-5, rtol=0)
    assert not torch.allclose(scaled, plain, atol=1e-3)


def test_the_first_latency_frames_wait_and_reset_starts_anew(net) -> None:
    sliding = SlidingStar(net, torch.zeros(256), torch.zeros(256), 8, 3)
    q_a = _clip(12, 3)
    answers = [sliding.push(frame) for frame in q_a[:5]]
    assert [a is None for a in answers] == [True, True, True, False, False]
    assert sliding.frames_pushed == 5
    sliding.reset()
    again = _streamed(sliding, q_a)
    fresh = _streamed(SlidingStar(net, torch.zeros(256), torch.zeros(256), 8, 3), q_a)
    torch.testing.assert_close(again, fresh, atol=0, rtol=0)
    assert sliding.flush().shape == (0, 22, 4)  # flushed: nothing waits


def test_bad_settings_and_frames_are_refused(net) -> None:
    codes = torch.zeros(256), torch.zeros(256)
    with pytest.raises(ValueError, match="lookahead_frames < window_frames"):
        SlidingStar(net, *codes, 8, 8)
    with pytest.raises(ValueError, match="shape_a must be"):
        SlidingStar(net, torch.zeros(11), codes[1], 8, 2)
    with pytest.raises(ValueError, match=r"q_a must be \(22, 4\)"):
        SlidingStar(net, *codes, 8, 2).push(torch.zeros(21, 4))
    with pytest.raises(ValueError, match="temporal_pe"):
        SlidingStar(StarNet(replace(SMALL, temporal_pe=True)).eval(), *codes, 8, 2)
    with pytest.raises(ValueError, match="eval mode"):
        SlidingStar(StarNet(SMALL), *codes, 8, 2)


def test_a_build_gain_streams_as_the_network_applies_it() -> None:
    torch.manual_seed(0)
    config = replace(SMALL, shape_encoder="descriptor", shape_feature_dim=3, build_gain=True)
    net = StarNet(config).eval()
    with torch.no_grad():
        net.gain.linear.weight.fill_(0.7)
    q_a, codes = _clip(12, 1), torch.tensor([[0.5, 0.2, 0.1], [1.5, 0.9, 1.2]])
    streamed = _streamed(SlidingStar(net, codes[0], codes[1], 12, 11), q_a)
    with torch.no_grad():
        expected = net(q_a[None], codes[:1], codes[1:])[0]
    torch.testing.assert_close(streamed, expected, atol=2e-6, rtol=0)
