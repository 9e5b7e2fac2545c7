"""``Stream``: STaR for live use, one frame in and one retargeted frame out (Decision 3).

    from star_retarget.retarget import Stream, load_character

    stream = Stream(load_character("Kaya.npz"), load_character("Ortiz.npz"))
    for q_a in frames:                  # (22, 4) each, as they arrive
        q_b = stream.push(q_a)          # frame t - latency_frames, None at first
    tail = stream.flush()               # the last latency_frames frames at the clip's end

The network's temporal attention looks at every frame of a pass, the future ones included.
A stream answers frame s once frame s + ``latency_frames`` has arrived, over a look-back
window of the last ``window_frames`` frames (s's own ``window_frames - latency_frames - 1``
past frames, s and its ``latency_frames`` future ones): exactly the network run on that
window (``model.stream.SlidingStar``, at one frame's encoders and one attention query per
frame). The latency is fixed: ``latency_frames`` frames, ``latency_s(fps)`` seconds plus the
compute time of a frame. Offline, ``--method star`` runs a clip of up to 240 frames in one
pass (longer ones in overlapping windows of 240): a streamed frame differs from it by what
the frames outside its window would have changed. ``benchmarks/stream_speed.py`` measures
that difference, frames per second and the latency; docs/onnx.md states them.

Frames are Q_A of the representation of Decision 2: the canonical 22 local rotations, joint
0's with the facing removed (the character turned to face +Z), as
``geometry.representation.encode_motion(motion).rotations`` gives them for a recorded clip.
The root joint passes through unchanged (Q_B = Q_A outside the 10 limb joints), so root
motion and the facing are the caller's, as in ``retarget``.

A model's calibration (``model.file.Calibration``) applies as far as a stream can: its
correction scale, frame by frame; not its window guard, which scores a whole pass of frames
against Copy's before answering any of them. A streamed frame is therefore compared with
offline ``star`` with ``guard=false``.
"""

from __future__ import annotations

import os

import torch
from torch import Tensor

from ..core import Character
from ..errors import StarError
from ..model.stream import SlidingStar
from .star import _Network  # the star method's model loading and cached shape codes

__all__ = ["DEFAULT_LATENCY_FRAMES", "DEFAULT_WINDOW_FRAMES", "Stream"]

# The offline method's pass (StarOptions.window_frames): a longer window strays further from
# it, a shorter one sees less of the clip (benchmarks/stream_speed.py).
DEFAULT_WINDOW_FRAMES = 240
DEFAULT_LATENCY_FRAMES = 24  # 0.4 s at 60 fps, within the 0.5 s of issue 37


class Stream:
    """Frame-by-frame STaR from ``source`` onto ``target`` (module docstring).

    Args:
        source: the source's skinned character, or None for a mesh-less rig (Decision 6).
        target: the target character.
        checkpoint: a model file or a packaged model's name; None: the packaged model.
        window_frames: frames of the look-back window, the answered frame's future ones
            included.
        latency_frames: the fixed latency in frames, in [0, window_frames).
        device: where the network runs.
    Raises:
        StarInputError: for a missing or unusable model file.
        StarError: for window sizes out of range or a model with ``temporal_pe``.
    """

    def __init__(
        self,
        source: Character | None,
        target: Character,
        checkpoint: str | os.PathLike | None = None,
        window_frames: int = DEFAULT_WINDOW_FRAMES,
        latency_frames: int = DEFAULT_LATENCY_FRAMES,
        device: torch.device | str = "cpu",
    ) -> None:
        network = _Network(checkpoint, torch.device(device))
        try:
            self._sliding = SlidingStar(
                network.model.net,
                network.shape_code(source),
                network.shape_code(target),
                window_frames,
                latency_frames,
                network.model.calibration.correction_scale,
            )
        except ValueError as err:
            raise StarError(f"Stream: {err}") from err

    @property
    def window_frames(self) -> int:
        """Frames of the look-back window."""
        return self._sliding.window_frames

    @property
    def latency_frames(self) -> int:
        """Frames between a frame's arrival and its answer."""
        return self._sliding.lookahead_frames

    def latency_s(self, fps: float) -> float:
        """The latency in seconds at ``fps`` frames per second, compute time not included."""
        return self.latency_frames / fps

    def push(self, rotations: Tensor) -> Tensor | None:
        """Take the next frame; return the frame ``latency_frames`` before it.

        Args:
            rotations: (22, 4) Q_A of the new frame (module docstring), any float dtype.
        Returns:
            (22, 4) Q_B of frame t - ``latency_frames`` in the input's dtype, or None for the
            first ``latency_frames`` frames.
        Raises:
            StarError: on a wrong shape.
        """
        try:
            out = self._sliding.push(rotations)
        except ValueError as err:
            raise StarError(f"Stream.push: {err}") from err
        return None if out is None else out.to(rotations)

    def flush(self) -> Tensor:
        """The frames still waiting at the end of a clip; the stream then starts anew.

        Returns:
            (n, 22, 4) Q_B of the last n = min(latency_frames, frames pushed) frames, float32.
        """
        return self._sliding.flush()
