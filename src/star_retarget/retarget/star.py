"""The STaR network as retargeting methods: ``star`` and ``star_optimize`` (Decisions 3, 9).

``star`` loads a model file once (``model.load_model``: weights, quaternion statistics and
the frozen PCT shape encoder), encodes each character's shape once per built method (1024
points drawn with a fixed seed, Decision 5; a mesh-less source has a zero code, Decision 6),
keeping the codes on disk for later processes (``shape_cache``, keyed by mesh and model file),
and runs the network over the clip in one pass. The network has no positional encoding, so
it runs on any length; a long clip goes through in overlapping windows of
``window_frames`` whose residuals are cross-faded, which bounds memory (the temporal
attention is quadratic in the window). Global motion is not learned (Decision 12).

A model file may carry a ``Calibration``: the scale s of its correction, Q_B = Q_A ⊗ ΔQ^s,
and a window guard (``retarget.guard``): each pass keeps its correction only where that
lowers the pass's Pen to at most ``guard_ratio`` x Copy's, else the pass is Copy, so no
pass ends with more penetration than Copy (the cross-faded overlap of two passes is not
scored) and a correction that removes little is not paid for in MSE_lc. The guard scores
each pass twice with the benchmark's own Pen (Copy and the correction), which is most of
``star``'s time on a long clip; ``--option guard=false`` skips it. The packaged ``star_v3``
is ``star_v2``'s network with a calibration: its model card gives the two numbers, and
docs/results/shape-code.md how both were chosen and the pairs held out from the choice.

``star_optimize`` warm-starts the test-time optimisation (``optimize``) at the network's Q_B
instead of Copy, with its guard (never above Copy's Pen on any window). L_con holds the result
near Copy, as in optimize, so the fit walks back the network's excess MSE_lc and keeps most of
its penetration fixes. From that start it takes fewer, larger and cheaper steps: 50 Adam steps
of 0.05 per window (optimize: up to 100 of 0.01), each measuring L_lp on 40 of the window's
frames drawn anew (an unbiased estimate at about a third of its cost), with the exact nearest
references searched every 17 steps (optimize: 10). λ_lp is relative (``lp_relative_power`` 1):
each window weighs L_lp / L0, the share of its start's penetration left, at λ_lp 15 · 0.1 cm
(optimize: one λ_lp of 10 for every window), so that deeply penetrating windows spend less
MSE_lc and ordinary ones remove more. The larger steps, not the warm start, make most of the
speed; the warm start pays at small budgets. docs/methods.md gives its figures against
optimize and Copy.

``runtime="onnxruntime"`` (``--runtime onnxruntime``) runs the network through onnxruntime
on its ONNX graph (``onnx_runtime``) instead of PyTorch, the same Q_B to float32 rounding.

The default model is the one shipped in the package (``model/weights/star_v3.safetensors``,
with its model card ``star_v3.md``); ``checkpoint=`` takes another model file, a packaged
one by its name (``star_v1.safetensors``).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from ..config import config_from_dict
from ..core import LIMB_JOINTS, Character
from ..data.build import build_descriptor
from ..data.scoring import PenetrationScorers
from ..data.self_contacts import ContactBodies
from ..errors import StarInputError
from ..geometry.quat import quat_slerp
from ..geometry.windows import join_windows, window_spans
from ..io import load_character
from ..model.file import (
    DEFAULT_MODEL,
    LoadedModel,
    default_model,
    load_model,
    packaged_model,
    resolve_model,
)
from ..model.pct import SHAPE_SEED, encode_vertices
from .guard import guard_window
from .methods import RetargetMethod, RetargetRequest, register_method
from .onnx_runtime import OnnxRetarget
from .optimize import OptimizeConfig, optimize_rotations
from .shape_cache import ShapeCodeCache, file_digest, mesh_digest

__all__ = [
    "DEFAULT_MODEL",
    "RUNTIMES",
    "StarOptimizeConfig",
    "StarOptions",
    "build_star",
    "build_star_optimize",
    "default_model",
    "packaged_model",
    "resolve_model",
]

RUNTIMES: tuple[str, ...] = ("torch", "onnxruntime")  # what runs the network (StarOptions)


@dataclass(frozen=True)
class StarOptimizeConfig(OptimizeConfig):
    """Settings of ``star_optimize`` (``--option KEY=VALUE``): optimize's, with its own
    defaults for a start that is already near the answer (module docstring)."""

    steps: int = 50
    min_steps: int = 50
    lr: float = 0.05
    lambda_lp: float = 15.0
    lp_frames: int | None = 40
    refresh_every: int = 17
    lp_relative_power: float = 1.0
    lp_reference_cm: float = 0.1


@dataclass(frozen=True)
class StarOptions:
    """Settings of ``star`` (``--option KEY=VALUE``).

    ``target_code`` is for ablations: ``own`` (the target's own shape code), ``zero`` (the
    code of a mesh-less rig), or a character file whose code every target is given instead.
    ``runtime`` runs the network in ``torch`` (default) or ``onnxruntime``. ``strength``
    scales the model's limb correction: Q_B = Q_A ⊗ ΔQ^(strength · s), a slerp from Q_A along
    the network's residual ΔQ, with s the model's ``Calibration.correction_scale`` (1 for a
    model without one); 0 gives Copy, 1 the model's correction, above 1 extrapolates.
    ``guard`` applies the model's window guard where it has one (``Calibration.guard_ratio``:
    a window keeps its correction only where its Pen is at most that x Copy's, else Copy;
    ``retarget.guard``); ``guard_ratio`` sets the ratio instead, for any model.
    """

    window_frames: int = 240  # frames per network pass of a long clip
    overlap_frames: int = 40  # shared by consecutive passes, cross-faded
    target_code: str = "own"
    runtime: str = "torch"  # or "onnxruntime" (``onnx_runtime``; the ``onnx`` extra)
    strength: float = 1.0
    guard: bool = True
    guard_ratio: float | None = None  # None: the model's own

    def __post_init__(self) -> None:
        if self.runtime not in RUNTIMES:
            raise ValueError(f"runtime must be one of {', '.join(RUNTIMES)}, got {self.runtime!r}")
        if self.window_frames < 3 or not 0 <= self.overlap_frames < self.window_frames // 2:
            raise ValueError("window_frames must be >= 3, overlap_frames in [0, window_frames / 2)")
        if not 0.0 <= self.strength <= 2.0:
            raise ValueError(f"strength must be in [0, 2], got {self.strength}")
        if self.guard_ratio is not None and not 0.0 < self.guard_ratio <= 1.0:
            raise ValueError(f"guard_ratio must be in (0, 1], got {self.guard_ratio}")
        if self.target_code not in ("own", "zero") and not Path(self.target_code).is_file():
            raise ValueError(
                f"target_code must be 'own', 'zero' or a character file, got {self.target_code!r}"
            )


class _Network:
    """A loaded model with its per-character shape codes (computed once each)."""

    def __init__(
        self, checkpoint: str | os.PathLike | None, device: torch.device, runtime: str = "torch"
    ) -> None:
        path = resolve_model(checkpoint)
        self.path = path
        self.model: LoadedModel = load_model(path, device)
        self.device = device
        self._codes: dict[int, tuple[Character, Tensor]] = {}
        self._stand_ins: dict[str, Character] = {}  # StarOptions.target_code files
        self._disk = ShapeCodeCache.from_environment()  # None: off (STAR_NO_CACHE)
        # The model file's identity in the cache keys, hashed once per built method.
        self._model_digest = file_digest(path) if self._disk is not None else ""
        # (q_a, shape_a, shape_b) -> q_b: the network in PyTorch or in onnxruntime.
        self.infer: Callable[[Tensor, Tensor, Tensor], Tensor] = (
            OnnxRetarget(self.model.net, self._model_digest)
            if runtime == "onnxruntime"
            else self.model.net
        )

    def shape_code(self, character: Character | None) -> Tensor:
        """(D,) frozen shape code of the character (the PCT feature or the build
        descriptor, as the model was trained), zero for a mesh-less rig."""
        if character is None:
            return torch.zeros(self.model.net.config.shape_feature_dim, device=self.device)
        key = id(character)  # the entry holds the character, so the id stays its own
        if key not in self._codes:
            self._codes[key] = (character, self._cached_encode(character))
        return self._codes[key][1]

    def _cached_encode(self, character: Character) -> Tensor:
        """``_encode`` through the on-disk cache (``shape_cache``), for both code kinds.

        Both are cached because both cost more than their key (a digest of the mesh): a PCT
        code is a network pass, a descriptor a distance from every vertex to every bone.
        """
        if self._disk is None:
            return self._encode(character)
        kind = "descriptor" if self.model.pct is None else f"pct:{SHAPE_SEED}"
        key = self._disk.key(self._model_digest, mesh_digest(character), kind)
        code = self._disk.load(key, self.model.net.config.shape_feature_dim)
        if code is None:
            code = self._encode(character)
            self._disk.store(key, code)
        return code.to(self.device)

    def _encode(self, character: Character) -> Tensor:
        if self.model.pct is None:  # the descriptor shape encoder
            features = self.model.net.config.descriptor_features
            return torch.from_numpy(build_descriptor(character, features)).to(self.device)
        generator = torch.Generator().manual_seed(SHAPE_SEED)
        vertices = torch.tensor(character.rest_vertices_cm, dtype=torch.float32)
        return encode_vertices(self.model.pct, vertices, generator, device=self.device)[0]

    @torch.no_grad()
    def target_code(self, target: Character, choice: str) -> Tensor:
        """(D,) the code the network is given for ``target`` (``StarOptions.target_code``)."""
        if choice == "own":
            return self.shape_code(target)
        if choice == "zero":
            return self.shape_code(None)
        if choice not in self._stand_ins:
            self._stand_ins[choice] = load_character(choice)
        return self.shape_code(self._stand_ins[choice])

    # No graph: star_optimize's steps backpropagate from this start, not through the network.
    @torch.no_grad()
    def windows(
        self, request: RetargetRequest, options: StarOptions
    ) -> tuple[list[tuple[int, int]], list[Tensor]]:
        """The clip's network passes: their [start, stop) spans and each pass's raw
        (W, 22, 4) Q_B, in the source's dtype."""
        q_a = request.source.rotations
        shape_a = self.shape_code(request.source_character)[None]
        shape_b = self.target_code(request.target_character, options.target_code)[None]
        spans = window_spans(q_a.shape[0], options.window_frames, options.overlap_frames)
        outputs = [
            self.infer(q_a[start:stop].to(self.device, torch.float32)[None], shape_a, shape_b)[
                0
            ].to(q_a)
            for start, stop in spans
        ]
        if not all(bool(torch.isfinite(q_b).all()) for q_b in outputs):
            # Finite weights can still overflow: one exponent bit flipped makes a weight 1e37.
            raise StarInputError(
                self.path, "the network's output is not finite: the model file is corrupt"
            )
        # The joints the network does not correct are the source's to the bit: its float32
        # pass rounds them, and a guard must score the pose that the join returns.
        kept = [j for j in range(q_a.shape[1]) if j not in LIMB_JOINTS]
        for (start, stop), q_b in zip(spans, outputs, strict=True):
            q_b[:, kept] = q_a[start:stop, kept]
        return spans, outputs

    def __call__(self, request: RetargetRequest, options: StarOptions) -> Tensor:
        """(T, 22, 4) the network's raw Q_B of the clip (no calibration, no guard)."""
        spans, outputs = self.windows(request, options)
        return join_windows(request.source.rotations, spans, outputs)

    def guard_ratio(self, options: StarOptions) -> float | None:
        """The window guard's ratio for these options, None for no guard."""
        if not options.guard:
            return None
        if options.guard_ratio is not None:
            return options.guard_ratio
        return self.model.calibration.guard_ratio


def _scaled(q_a: Tensor, q_b: Tensor, scale: float) -> Tensor:
    """(T, 22, 4) Q_A ⊗ ΔQ^s: the slerp from Q_A along the network's correction, on the limb
    joints it corrects; the other joints are Q_A's to the bit, as ``q_b``'s are."""
    if scale == 1.0:
        return q_b
    limbs = list(LIMB_JOINTS)
    scaled = q_a.clone()
    scaled[:, limbs] = quat_slerp(q_a[:, limbs], q_b[:, limbs], scale)
    return scaled


@register_method("star", default_model=default_model, devices=("cpu", "cuda"))
def build_star(
    checkpoint: str | os.PathLike | None, options: Mapping[str, object], device: torch.device
) -> RetargetMethod:
    """STaR: Q_B = Q_A ⊗ ΔQ^s from the trained network (the packaged one by default), s its
    calibrated scale times ``strength``, guarded window by window where the model says so.

    Raises:
        StarInputError: for a missing, corrupt, truncated or mismatched model file, or a
            bad option.
    """
    settings = config_from_dict(StarOptions, options, "--option")
    network = _Network(checkpoint, device, settings.runtime)
    scale = settings.strength * network.model.calibration.correction_scale
    ratio = network.guard_ratio(settings)

    def run(request: RetargetRequest) -> Tensor:
        q_a = request.source.rotations
        spans, outputs = network.windows(request, settings)
        if ratio is None:
            return _scaled(q_a, join_windows(q_a, spans, outputs), scale)
        # Each pass is guarded on its own frames before the passes are cross-faded; the
        # clip's own memo scores the Copy frames that consecutive passes share once.
        scorer = request.target_scorer(PenetrationScorers(memo=True))
        kept = []
        for (start, stop), q_b in zip(spans, outputs, strict=True):
            q_copy = q_a[start:stop].clone()  # the result owns its frames, as a pass's do
            q_b = _scaled(q_copy, q_b, scale)
            kept.append(guard_window([q_b], q_copy, request.target_offsets, scorer, ratio))
        return join_windows(q_a, spans, kept)

    return run


@register_method("star_optimize", default_model=default_model)
def build_star_optimize(
    checkpoint: str | os.PathLike | None, options: Mapping[str, object], device: torch.device
) -> RetargetMethod:
    """Test-time optimisation warm-started at the network's output; ``options`` are
    ``StarOptimizeConfig`` fields."""
    config = StarOptimizeConfig.from_options(options)
    network = _Network(checkpoint, device)
    scorers, bodies = PenetrationScorers(), ContactBodies()

    def run(request: RetargetRequest) -> Tensor:
        scorer = request.target_scorer(scorers) if config.guard else None
        start = network(request, StarOptions())  # the raw network, as it was trained
        return optimize_rotations(request, config, start=start, scorer=scorer, bodies=bodies)

    return run
