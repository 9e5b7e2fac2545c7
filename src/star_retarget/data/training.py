"""Training batches: source windows, targets, frozen shape features and L_lp samples.

Decision 7's sampling on the Decision 12 training set (``data.clips``): each item takes a
uniformly random training clip A and a uniformly random 60-frame window of it; with
probability 0.5 B := A (gamma_B = gamma_A, the shape of A's character, L_lp only where A's
mesh is skinned on A's rig), else B is a uniformly random seen character with gamma_B its npz
skeleton, root at (0, skeleton[0].y, 0). Everything random comes from one generator, so the
same seed gives the same global batch in one process or split over several (DDP).

Shape codes of every body are computed once: by the frozen PCT (Decision 9), for
``shape_draws`` seeded point draws each, an item picking one draw (the paper redraws the
points every forward; a frozen encoder makes a cache of draws equivalent to fresh draws of
the same few), or as the build descriptor (``data.build``). Shape augmentation adds seeded
bodies made from each target's own mesh; a cross pair draws one per batch item.
L_lp samples (Decision 4) are drawn once per body and epoch.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor

from ..core import Character
from ..geometry.representation import MotionTensors, encode_motion
from ..geometry.windows import random_window_start
from ..io import load_character, load_motion
from ..losses import LimbSamples, LossConfig, PenetrationGroup, sample_limb_vertices
from ..model.pct import PCT, encode_vertices
from .batch import MotionBatch
from .build import BuildRange, augment_build, build_descriptor, random_part_amounts
from .clips import TrainingClip, TrainingSet
from .progress import track

__all__ = ["TrainBatch", "TrainingData", "quaternion_statistics"]

log = logging.getLogger(__name__)


def quaternion_statistics(clips: list[MotionTensors]) -> tuple[Tensor, Tensor]:
    """(22, 4) mean and std of Q over every frame of the clips (Decision 2; std 0 -> 1).

    Computed in float64 on the raw quaternions, as [C] ``Feeder.load_data``.
    """
    q = torch.cat([c.rotations for c in clips]).to(torch.float64)  # (N, 22, 4)
    std = q.std(dim=0, unbiased=False)
    return q.mean(dim=0).float(), torch.where(std == 0, torch.ones_like(std), std).float()


@dataclass(frozen=True, eq=False)
class TrainBatch:
    """A global batch of B items.

    Attributes:
        source: Q_A, X_A, gamma_A and the frame mask of each item's window.
        target_offsets: (B, 22, 3) gamma_B, cm.
        shape_a, shape_b: (B, D) frozen shape codes of A and B (zero for a mesh-less A).
        is_self: (B,) bool, B = A.
        mesh: (B,) int64 index of B's body in ``TrainingData.meshes``, -1 without one.
        lp_frames: (B, F) int64 frames on which L_lp is measured, or None for all.
    """

    source: MotionBatch
    target_offsets: Tensor
    shape_a: Tensor
    shape_b: Tensor
    is_self: Tensor
    mesh: Tensor
    lp_frames: Tensor | None

    def to(self, device: torch.device) -> TrainBatch:
        return dataclasses.replace(
            self,
            source=self.source.to(device),
            **{
                name: getattr(self, name).to(device)
                for name in ("target_offsets", "shape_a", "shape_b", "is_self", "mesh")
            },
            lp_frames=None if self.lp_frames is None else self.lp_frames.to(device),
        )


class TrainingData:
    """The encoded training clips, the training bodies and their frozen shape codes.

    Bodies are the meshes of the seen characters (the targets, first), of the other source
    characters, then ``augment_bodies`` augmented bodies of each target (``data.build``: each
    part inflated or slimmed along its normals, the skeleton unchanged), then ``val_bodies``
    more of each target, drawn with another seed and used only by the validation.

    Args:
        training: the Decision 12 training set.
        pct: the frozen shape encoder, or None for the descriptor shape code.
        losses: sample sizes of L_lp (``num_limb_vertices``, ``num_reference_vertices``).
        shape_draws: point draws encoded per original character (PCT); an augmented body
            gets one draw, repeated. The descriptor is deterministic: one "draw".
        max_clips: keep only the first training clips (tests).
        seed: of the point draws and of the augmented bodies.
        augment_bodies: augmented training bodies per target (0: no augmentation).
        val_bodies: held-out augmented bodies per target for the validation.
        build_range: the augmentation's ranges (None: ``BuildRange()``).
        descriptor_features: the build values of the descriptor code (``build_descriptor``).
    """

    def __init__(
        self,
        training: TrainingSet,
        pct: PCT | None,
        losses: LossConfig,
        shape_draws: int = 8,
        max_clips: int | None = None,
        seed: int = 0,
        augment_bodies: int = 0,
        val_bodies: int = 0,
        build_range: BuildRange | None = None,
        descriptor_features: Sequence[str] = (),
    ) -> None:
        build_range = build_range or BuildRange()
        self.losses = losses
        self.train_clips = list(training.train[:max_clips])
        self.validation_clips = list(training.validation[: max_clips and max(1, max_clips // 8)])
        sources = self.train_clips + self.validation_clips
        self.clips: dict[Path, MotionTensors] = {}
        for clip in track(sources, "encode clips", "clip"):
            self.clips[clip.path] = encode_motion(load_motion(clip.path))
        self.stats = quaternion_statistics([self.clips[c.path] for c in self.train_clips])
        paths = list(training.targets) + sorted(
            {c.character for c in sources if c.character is not None} - set(training.targets)
        )
        originals = [load_character(p) for p in paths]
        self.mesh_index = {p: i for i, p in enumerate(paths)}
        self.num_targets = len(training.targets)
        augmented = torch.Generator().manual_seed(seed + 1)
        held_out = torch.Generator().manual_seed(seed + 2)

        def augment(count: int, generator: torch.Generator, tag: str) -> list[list[int]]:
            groups = []
            for target in range(self.num_targets):
                base = originals[target]
                groups.append(list(range(len(self.meshes), len(self.meshes) + count)))
                self.meshes += [
                    augment_build(base, random_part_amounts(generator, build_range),
                                  f"{base.name}+{tag}{k}")
                    for k in range(count)
                ]  # fmt: skip
                self.origin += [target] * count
            return groups

        self.meshes: list[Character] = list(originals)
        self.origin: list[int] = list(range(len(originals)))  # each body's original character
        self.augmented_bodies = augment(augment_bodies, augmented, "build")
        self.num_training_bodies = len(self.meshes)
        self.validation_bodies = list(range(self.num_targets)) + [
            b for group in augment(val_bodies, held_out, "heldout") for b in group
        ]
        draw_generator = torch.Generator().manual_seed(seed)
        draws = 1 if pct is None else shape_draws
        # An augmented body gets one PCT draw, repeated (each draw costs a PCT pass).
        self.shapes = torch.stack([
            self._shape_code(pct, m, draws if i < len(originals) else 1, draw_generator,
                             descriptor_features)
            .expand(draws, -1)
            for i, m in enumerate(track(self.meshes, "shape codes", "shape"))
        ])  # (M, draws, D)  # fmt: skip
        self.mesh_offsets = [torch.tensor(originals[o].skeleton.offsets_cm, dtype=torch.float32)
                             for o in self.origin]  # fmt: skip
        self.target_offsets = torch.stack([o.clone() for o in self.mesh_offsets])
        self.target_offsets[:, 0, 0] = 0.0  # Decision 7: root at (0, skeleton[0].y, 0)
        self.target_offsets[:, 0, 2] = 0.0
        self.samples: list[LimbSamples] = []

    @staticmethod
    def _shape_code(
        pct: PCT | None,
        character: Character,
        draws: int,
        generator: torch.Generator,
        features: Sequence[str],
    ) -> Tensor:
        """(draws, D) frozen shape codes of a body (D = 1024 with PCT, else the build's)."""
        if pct is None:
            return torch.from_numpy(build_descriptor(character, features))[None]
        vertices = torch.tensor(character.rest_vertices_cm, dtype=torch.float32)
        return encode_vertices(pct, vertices, generator, draws)

    def shape_statistics(self) -> tuple[Tensor, Tensor]:
        """(D,) mean and std of the training bodies' shape codes (validation bodies excluded)."""
        codes = self.shapes[: self.num_training_bodies].flatten(0, 1).double()
        return codes.mean(0).float(), codes.std(0, unbiased=False).float()

    def resample_limbs(self, generator: torch.Generator) -> None:
        """Draw every mesh's L_lp vertices anew (Decision 4: once per epoch)."""
        self.samples = [
            sample_limb_vertices(
                m.rest_vertices_cm,
                m.rest_vertex_normals,
                m.skinning_weights,
                m.limb_vertex_idx,
                generator,
                self.losses.num_limb_vertices,
                self.losses.num_reference_vertices,
            )
            for m in self.meshes[: self.num_training_bodies]
        ]

    def source_shape(self, clip: TrainingClip, draw: int) -> Tensor:
        """(D,) frozen shape code of a source clip's character, draw ``draw``."""
        if clip.character is None:  # Decision 6: a mesh-less rig has a zero shape encoding
            return torch.zeros(self.shapes.shape[-1])
        return self.shapes[self.mesh_index[clip.character], draw]

    def batch(
        self,
        generator: torch.Generator,
        batch_size: int,
        window_frames: int,
        self_prob: float,
        lp_frames: int | None,
        augment_prob: float = 0.0,
    ) -> TrainBatch:
        """One global batch drawn from ``generator`` (Decision 7's sampling, module docstring);
        a cross pair's target is one of its augmented bodies with probability ``augment_prob``."""
        windows, offsets, shape_a, shape_b, is_self, mesh = [], [], [], [], [], []
        draws = self.shapes.shape[1]

        def pick(n: int) -> int:
            return int(torch.randint(n, (), generator=generator))

        for _ in range(batch_size):
            clip = self.train_clips[pick(len(self.train_clips))]
            tensors = self.clips[clip.path]
            start = random_window_start(tensors.num_frames, window_frames, generator)
            windows.append(tensors.window(start, window_frames))
            shape_a.append(self.source_shape(clip, pick(draws)))
            if float(torch.rand((), generator=generator)) < self_prob:
                is_self.append(True)
                offsets.append(windows[-1].offsets.float())
                shape_b.append(shape_a[-1])
                mesh.append(self.mesh_index[clip.character] if clip.mesh_matches else -1)
            else:
                target = pick(self.num_targets)
                bodies = self.augmented_bodies[target] if self.augmented_bodies else []
                if bodies and float(torch.rand((), generator=generator)) < augment_prob:
                    target = bodies[pick(len(bodies))]
                is_self.append(False)
                offsets.append(self.target_offsets[target])
                shape_b.append(self.shapes[target, pick(draws)])
                mesh.append(target)
        frames = None
        if lp_frames is not None:
            frames = torch.stack([
                torch.randperm(window_frames, generator=generator)[:lp_frames].sort().values
                for _ in range(batch_size)
            ])  # fmt: skip
        source = MotionBatch.from_clips(windows, window_frames)
        if frames is not None:  # a padded frame is never measured: clamp into the clip
            frames = torch.minimum(frames, source.mask.sum(1, keepdim=True) - 1)
        return TrainBatch(
            source,
            torch.stack(offsets),
            torch.stack(shape_a),
            torch.stack(shape_b),
            torch.tensor(is_self),
            torch.tensor(mesh),
            frames,
        )

    def penetration_groups(
        self, batch: TrainBatch, items: Tensor, device: torch.device
    ) -> list[PenetrationGroup]:
        """L_lp groups of the items ``items`` (global indices) of ``batch``, one per mesh,
        with item indices local to that slice."""
        groups = []
        local_mesh = batch.mesh[items]
        for index in torch.unique(local_mesh).tolist():
            if index < 0:
                continue
            local = torch.nonzero(local_mesh == index).flatten()
            frames = None if batch.lp_frames is None else batch.lp_frames[items][local]
            groups.append(
                PenetrationGroup(
                    local.to(device),
                    self.mesh_offsets[index].to(device),
                    self.samples[index].to(device),
                    frames=None if frames is None else frames.to(device),
                )
            )
        return groups
