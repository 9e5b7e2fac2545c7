"""Evaluate retargeting methods on pairs, window by window (Decisions 5 and 12).

For a pair (source clip A on its rig, target character B, optionally B's own clip of the
motion), every 120-frame window is an independent sample:

- Representation (Decision 2) of each whole clip, computed once and sliced per window.
- floor_diff = min_j y of A's local positions − same for B's GT, at the clips' first frame;
  gamma_B = B's GT clip skeleton with root (0, y0_B + floor_diff, 0) when GT exists, else the
  npz skeleton with root (0, skeleton[0].y, 0) (Decision 5).
- h_A, h_B: Decision 2 heights of the window's skeletons; D_B = (v_A h_B / h_A, r_A) under the
  default root policy ``height``, or another policy of ``retarget.root`` (``root=``).
- MSE on ``put_in_world`` of both, MSE_lc on local positions, against B's GT (GT windows only);
  MSE_root the same on the root joint alone (the root path);
  Curv on FK(Q_B, gamma_B); Pen by skinning every target vertex with Q_B on the LBS skeleton
  (``lbs_skeleton="motion"``: gamma_B, [C]'s choice; "npz": the mesh's bind skeleton), root
  zeroed (penetration is invariant to a rigid move); characters in ``exclude_from_pen`` skip it.
- Feet (``retarget.feet``): the source's contacts from its whole clip, sliced per window; foot
  skate, floor penetration and float of the window decoded into the source's world (the root
  height at the window's start integrated from the clip's start, floor at the source's y = 0).
  The GT row's feet are Mixamo's own clip in its own world. A method named ``NAME+lock``
  (``LOCK_SUFFIX``) is NAME followed by the foot-lock pass in that world; its root move (up or
  down) is added to the world positions of MSE, and its leg rotations go into everything. NAME
  runs once per window for both rows, and the frames the lock leaves alone reuse NAME's Pen.
- Self-contacts (``data.self_contacts``, docs/contacts.md): the source's from its whole clip on
  its own mesh (a proxy body fitted to its skeleton when it has none), sliced per window; each
  row's on the target posed as for Pen, scored against them (``SelfContactScore``).

Speed: each file is read and encoded once per runner (its caches live on the instance);
vertices are skinned in float32; a frame's penetration is reused when the same target is
skinned with bitwise identical frame rotations and skeleton (e.g. overlapping windows, or one
GT clip driven from several sources), which changes no definition.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from torch import Tensor

from ..core import CANONICAL_PARENTS, Character, Skeleton
from ..data.scoring import PenetrationScorer
from ..data.self_contacts import ContactBody, proxy_character
from ..errors import StarInputError
from ..geometry import forward_kinematics
from ..geometry.representation import (
    MotionTensors,
    decode,
    encode_motion,
    height_cm,
    put_in_world,
)
from ..geometry.windows import window_starts
from ..io import load_character, load_motion
from ..metrics import FootContacts, joint_curvature, mse, mse_sq
from ..metrics.self_contacts import SelfContactScore, score_self_contacts
from ..retarget.api import target_offsets
from ..retarget.feet import FootGeometry, FootReport, foot_report, positions_contacts
from ..retarget.footlock import foot_lock
from ..retarget.methods import RetargetRequest, build_method
from ..retarget.root import BENCHMARK_ROOT, check_root_policy, root_displacement, root_scales
from .definition import Pair

__all__ = [
    "GT_METHOD",
    "LOCK_SUFFIX",
    "TRAJECTORY_JOINT",
    "PairResult",
    "Runner",
    "WindowResult",
    "split_lock",
]

GT_METHOD = "gt"  # Q_B = the target's own Mixamo clip; the runner provides it, not a registry
LOCK_SUFFIX = "+lock"  # "copy+lock": the method, then the foot-lock pass (retarget.footlock)
TRAJECTORY_JOINT = 17  # LeftHand: the trajectory kept per window for the plots
_FPS_TOLERANCE = 1e-2  # relative; Mixamo's Frame Time 0.016667 is 59.9988 fps


@dataclass(frozen=True, eq=False)
class WindowResult:
    """The metrics of one method on one window.

    Attributes:
        start: first frame of the window in the clip.
        mse, mse_lc, mse_sq: Decision 5 errors against GT (None without GT).
        pen: penetration rate, a fraction (None when the target is excluded from Pen).
        pen_per_frame: (T,) per-frame rate (None like ``pen``).
        curv_joints: (22,) per-joint curvature, m/s².
        trajectory_cm: (T, 3) local position of ``TRAJECTORY_JOINT``, cm.
        mse_root: MSE of the root joint alone against GT (None without GT).
        feet: the foot metrics against the source's contacts (None for the source row).
        self_contacts: the self-contacts kept of the source's (None for the source row, or
            when the runner measures none).
    """

    start: int
    mse: float | None
    mse_lc: float | None
    mse_sq: float | None
    pen: float | None
    pen_per_frame: np.ndarray | None
    curv_joints: np.ndarray
    trajectory_cm: np.ndarray
    mse_root: float | None = None
    feet: FootReport | None = None
    self_contacts: SelfContactScore | None = None


@dataclass(frozen=True, eq=False)
class PairResult:
    """All windows of one pair: the source's own curvature and each method's metrics.

    Attributes:
        pair: the pair.
        source: per window, the source's metrics (curvature and trajectory only).
        methods: method name -> its windows (``gt`` only when the pair has GT).
    """

    pair: Pair
    source: list[WindowResult]
    methods: dict[str, list[WindowResult]]


@dataclass(frozen=True, eq=False)
class _Clip:
    tensors: MotionTensors
    fps: float
    rise: Tensor  # (T,) world root height minus frame 0's, cm
    contacts: FootContacts  # of the whole clip


def split_lock(name: str) -> tuple[str, bool]:
    """A row name as (method, locked): "copy+lock" -> ("copy", True), "copy" -> ("copy", False)."""
    if name.endswith(LOCK_SUFFIX):
        return name[: -len(LOCK_SUFFIX)], True
    return name, False


def _digest(*tensors: Tensor) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for t in tensors:
        h.update(t.detach().contiguous().numpy().tobytes())
    return h.digest()


class Runner:
    """Runs methods on pairs; holds the per-run caches of clips, characters and Pen.

    Args:
        methods: names of registered methods (``retarget.methods``), each optionally with
            ``LOCK_SUFFIX`` (the foot-lock pass after it), or ``"gt"``; each method is built
            once, here (NAME and NAME+lock share one build).
        checkpoint: passed to the methods that use a trained model.
        options: method name -> its settings (e.g. ``{"optimize": {"lambda_lp": "30"}}``).
        exclude_from_pen: target character names (file stems) without a Pen value.
        window_frames: window length (Decision 12: 120).
        fps: required frame rate of every clip, or None to accept any (source and GT
            must still agree).
        lbs_skeleton: "motion" (gamma_B, default) or "npz" (Decision 5 switch).
        root: the root policy of the method rows' global motion (``retarget.root``; default
            "height", the paper's protocol). The GT row's MSE uses it too (the source's global
            motion, as [C] measures every row).
        pen: compute Pen (the slowest metric by far); False leaves it None everywhere.
        self_contacts: measure the self-contacts kept (``WindowResult.self_contacts``).
    """

    def __init__(
        self,
        methods: Sequence[str],
        checkpoint: str | os.PathLike | None = None,
        options: Mapping[str, Mapping[str, object]] | None = None,
        exclude_from_pen: frozenset[str] = frozenset(),
        window_frames: int = 120,
        fps: float | None = None,
        lbs_skeleton: Literal["motion", "npz"] = "motion",
        root: str = BENCHMARK_ROOT,
        pen: bool = True,
        self_contacts: bool = False,
    ) -> None:
        if lbs_skeleton not in ("motion", "npz"):
            raise ValueError(f"lbs_skeleton must be 'motion' or 'npz', got {lbs_skeleton!r}")
        self.root = check_root_policy(root)
        self.pen = pen
        self.self_contacts = self_contacts
        options = options or {}
        built = {
            base: build_method(base, checkpoint, options.get(base))
            for base in dict.fromkeys(split_lock(n)[0] for n in methods if n != GT_METHOD)
        }
        self.methods = {
            name: None if name == GT_METHOD else built[split_lock(name)[0]] for name in methods
        }
        self.exclude_from_pen = exclude_from_pen
        self.window_frames = window_frames
        self.fps = fps
        self.lbs_skeleton = lbs_skeleton
        self._clips: dict[Path, _Clip] = {}
        self._characters: dict[Path, Character] = {}
        self._targets: dict[Path, PenetrationScorer] = {}
        self._feet_geometry: dict[Path, FootGeometry] = {}
        self._pen: dict[tuple[Path, bytes, bytes], float] = {}  # per frame
        self._bodies: dict[Path, ContactBody] = {}
        self._source_contacts: dict[tuple[Path, Path | None], Tensor] = {}  # (T, P) per clip
        self._contacts: dict[tuple[Path, bytes, bytes], Tensor] = {}  # (P,) per target frame

    # -- cached inputs -------------------------------------------------------------------
    def _clip(self, path: Path) -> _Clip:
        if path not in self._clips:
            motion = load_motion(path)
            if self.fps is not None and abs(motion.fps - self.fps) > _FPS_TOLERANCE * self.fps:
                raise StarInputError(
                    path, f"{motion.fps:.4f} fps; the benchmark needs {self.fps:g}"
                )
            tensors = encode_motion(motion)
            _, positions = forward_kinematics(
                torch.tensor(motion.rotations),
                torch.tensor(motion.skeleton.offsets_cm),
                CANONICAL_PARENTS,
                torch.tensor(motion.root_positions_cm),
            )
            root_y = torch.tensor(motion.root_positions_cm[:, 1])
            self._clips[path] = _Clip(
                tensors,
                motion.fps,
                root_y - root_y[0],
                positions_contacts(positions, motion.fps, tensors.height_cm),
            )
        return self._clips[path]

    def _character(self, path: Path) -> Character:
        if path not in self._characters:
            character = load_character(path)
            if not character.skeleton.is_canonical:
                raise StarInputError(path, "the character is not on the canonical 22 joints")
            self._characters[path] = character
        return self._characters[path]

    def _foot_geometry(self, path: Path) -> FootGeometry:
        if path not in self._feet_geometry:
            self._feet_geometry[path] = FootGeometry.of(self._character(path))
        return self._feet_geometry[path]

    def _target(self, path: Path) -> PenetrationScorer:
        if path not in self._targets:
            self._targets[path] = PenetrationScorer(self._character(path))
        return self._targets[path]

    def _body(self, path: Path) -> ContactBody:
        if path not in self._bodies:
            self._bodies[path] = ContactBody(self._character(path))
        return self._bodies[path]

    def _source_self_contacts(self, pair: Pair, clip: _Clip) -> Tensor:
        """(T, P) pair distances of the source's whole clip on its mesh, or a proxy's, cm."""
        key = (pair.source_motion, pair.source_character)
        if key not in self._source_contacts:
            tensors = clip.tensors
            if pair.source_character is None:
                proxy = proxy_character(Skeleton.canonical(tensors.offsets.numpy()))
                body, offsets = ContactBody(proxy), torch.tensor(proxy.skeleton.offsets_cm)
            else:
                body, offsets = self._body(pair.source_character), tensors.offsets
            self._source_contacts[key] = body.distances(
                tensors.rotations, offsets, tensors.height_cm
            )
        return self._source_contacts[key]

    def _target_self_contacts(
        self, target_path: Path, rotations: Tensor, offsets: Tensor
    ) -> Tensor:
        """(T, P) pair distances of the target posed as for Pen, computed once per frame."""
        if self.lbs_skeleton == "npz":
            offsets = torch.tensor(self._character(target_path).skeleton.offsets_cm)
        lbs = offsets.detach().to(torch.float64).clone()
        lbs[0] = 0.0
        body, height = self._body(target_path), float(height_cm(offsets))
        distances = self._per_frame(
            self._contacts, target_path, lbs, rotations, lambda r: body.distances(r, lbs, height)
        )
        return torch.stack(distances)

    @staticmethod
    def _per_frame(
        cache: dict, target_path: Path, lbs: Tensor, rotations: Tensor, compute: Callable
    ) -> list:
        """``compute(frames)``'s value of each frame, computed once per distinct (target, LBS
        skeleton, frame rotations) and kept in ``cache``: a clip's last window overlaps the one
        before it (17 % of the full benchmark's window frames), one GT clip serves several
        sources, and Copy can equal GT."""
        rotations = rotations.to(torch.float64)
        skeleton_key = _digest(lbs)
        keys = [(target_path, skeleton_key, _digest(frame)) for frame in rotations]
        todo = {key: t for t, key in enumerate(keys) if key not in cache}
        if todo:
            frames = torch.tensor(list(todo.values()))
            cache.update(zip(todo, compute(rotations[frames]), strict=True))
        return [cache[key] for key in keys]

    # -- metrics -------------------------------------------------------------------------
    def _penetration(self, target_path: Path, rotations: Tensor, offsets: Tensor) -> np.ndarray:
        """(T,) per-frame penetration rate of the target posed by rotations on offsets.

        A frame's rate depends only on its pose, so it is computed once per distinct pose
        (``_per_frame``).
        """
        scorer = self._target(target_path)
        if self.lbs_skeleton == "npz":
            offsets = torch.tensor(scorer.character.skeleton.offsets_cm, dtype=torch.float64)
        lbs = scorer.lbs_offsets(offsets)
        rates = self._per_frame(
            self._pen, target_path, lbs, rotations, lambda r: scorer(r, lbs).tolist()
        )
        return np.array(rates)

    def _feet(
        self,
        target_path: Path,
        rotations: Tensor,
        displacement: Tensor,
        offsets: Tensor,
        root_y_cm: float,
        floor_cm: float,
        contacts: FootContacts,
        fps: float,
        lock: bool,
    ) -> tuple[Tensor, Tensor | None, FootReport]:
        """A window decoded into its clip's world, optionally foot-locked, and its feet.

        The window starts facing +Z with its root at (0, root_y_cm, 0) above the clip's floor
        shift, which is added back (y = 0 is the clip's floor; skate and floor do not depend
        on the start's x/z or facing).

        Returns:
            the window's rotations Q (the foot lock's leg rotations in), the (T,)
            vertical move of the root in cm (None without lock), and the foot metrics.
        """
        feet = self._foot_geometry(target_path)
        initial_root = offsets.new_tensor([0.0, root_y_cm, 0.0])
        world_rotations, root = decode(
            rotations, displacement, offsets, initial_root=initial_root, floor_cm=floor_cm
        )
        root_shift = None
        if lock:
            locked, locked_root = foot_lock(world_rotations, root, offsets, feet, contacts, fps)
            rotations = torch.cat((rotations[:, :1], locked[:, 1:]), dim=1)
            root_shift = locked_root[:, 1] - root[:, 1]
            world_rotations, root = locked, locked_root
        global_rotations, positions = forward_kinematics(
            world_rotations, offsets, CANONICAL_PARENTS, root
        )
        return rotations, root_shift, foot_report(global_rotations, positions, feet, contacts, fps)

    def _evaluate(
        self,
        pair: Pair,
        rotations: Tensor,
        offsets: Tensor,
        displacement: Tensor,
        fps: float,
        gt: MotionTensors | None,
        start: int,
        root_shift: Tensor | None,
        feet: FootReport,
        source_contacts: tuple[Tensor, float] | None,
    ) -> WindowResult:
        _, local = forward_kinematics(rotations.to(torch.float64), offsets, CANONICAL_PARENTS)
        errors: tuple[float | None, ...] = (None, None, None, None)
        if gt is not None:
            h_gt = float(height_cm(gt.offsets))  # get_height of the GT's frame 0: its bones
            world = put_in_world(local, displacement)
            if root_shift is not None:  # the foot lock's root move is global motion
                world = world + root_shift[:, None, None] * world.new_tensor([0.0, 1.0, 0.0])
            world_gt = put_in_world(gt.local_positions, gt.displacement)
            errors = (
                float(mse(world, world_gt, h_gt)),
                float(mse(local, gt.local_positions, h_gt)),
                float(mse_sq(world, world_gt, h_gt)),
                float(mse(world[:, :1], world_gt[:, :1], h_gt)),
            )
        pen_frames = None
        if self.pen and pair.target_character.stem not in self.exclude_from_pen:
            pen_frames = self._penetration(pair.target_character, rotations, offsets)
        self_contacts = None
        if source_contacts is not None:
            source_cm, source_size = source_contacts
            target_cm = self._target_self_contacts(pair.target_character, rotations, offsets)
            self_contacts = score_self_contacts(
                source_cm, target_cm, source_size, float(height_cm(offsets))
            )
        return WindowResult(
            start=start,
            mse=errors[0],
            mse_lc=errors[1],
            mse_sq=errors[2],
            pen=None if pen_frames is None else float(pen_frames.mean()),
            pen_per_frame=pen_frames,
            curv_joints=joint_curvature(local, fps).numpy(),
            trajectory_cm=local[:, TRAJECTORY_JOINT].numpy(),
            mse_root=errors[3],
            feet=feet,
            self_contacts=self_contacts,
        )

    def run(self, pair: Pair, starts: Sequence[int] | None = None) -> PairResult:
        """The windows of one pair (all, or those at ``starts``), for the source and each method.

        Raises:
            StarInputError: if a file is unreadable, the GT clip's length or frame rate
                differs from the source's, or a clip has the wrong frame rate.
        """
        source = self._clip(pair.source_motion)
        gt = None if pair.gt_motion is None else self._clip(pair.gt_motion)
        num_frames = source.tensors.num_frames
        if gt is not None:
            if gt.tensors.num_frames != num_frames:
                raise StarInputError(
                    pair.gt_motion,
                    f"{gt.tensors.num_frames} frames, the source has {num_frames}",
                )
            if abs(gt.fps - source.fps) > _FPS_TOLERANCE * source.fps:
                raise StarInputError(
                    pair.gt_motion, f"{gt.fps:.4f} fps; the source has {source.fps:.4f}"
                )
        target = self._character(pair.target_character)
        source_character = (
            None if pair.source_character is None else self._character(pair.source_character)
        )
        npz_offsets = torch.tensor(target.skeleton.offsets_cm, dtype=torch.float64)
        npz_offsets[0] = torch.tensor([0.0, float(npz_offsets[0, 1]), 0.0], dtype=torch.float64)
        # Without GT the feet need the target's height above the floor, which the npz root
        # (Pen and Curv's gamma_B) does not give: retarget()'s rule, floor_diff on Q_A.
        feet_root_y = None
        if gt is None:
            feet_root_y = float(target_offsets(source.tensors, target)[0, 1])

        floor_diff = torch.zeros((), dtype=torch.float64)
        if gt is not None:
            # Decision 5: floor_diff from the clips' first frames (not each window's); the GT
            # is not shifted. This reproduces Appendix A's Copy 0.0330 / 0.0112 exactly.
            floor_diff = (
                source.tensors.local_positions[0, :, 1].min()
                - gt.tensors.local_positions[0, :, 1].min()
            )
        source_windows: list[WindowResult] = []
        method_windows: dict[str, list[WindowResult]] = {name: [] for name in self.methods}
        if starts is None:
            starts = window_starts(num_frames, self.window_frames)
        elif any(not 0 <= s <= num_frames - self.window_frames for s in starts):
            raise ValueError(f"window starts {list(starts)} outside the clip's {num_frames} frames")
        for start in starts:
            window_a = source.tensors.window(start, self.window_frames)
            window_b = None if gt is None else gt.tensors.window(start, self.window_frames)
            if window_b is None:
                offsets = npz_offsets
            else:
                offsets = window_b.offsets.clone()
                offsets[0, 1] += floor_diff
            source_windows.append(
                WindowResult(
                    start, None, None, None, None, None,
                    joint_curvature(window_a.local_positions, source.fps).numpy(),
                    window_a.local_positions[:, TRAJECTORY_JOINT].numpy(),
                )
            )  # fmt: skip
            stop = start + self.window_frames
            contacts = source.contacts.slice(start, stop)
            source_contacts = None
            if self.self_contacts:
                whole = self._source_self_contacts(pair, source)
                source_contacts = (whole[start:stop], source.tensors.height_cm)
            displacement = root_displacement(
                window_a.displacement, self.root, window_a.offsets, offsets
            )
            vertical = root_scales(self.root, window_a.offsets, offsets)[1]
            root_y = float(offsets[0, 1]) if feet_root_y is None else feet_root_y
            root_y += vertical * float(source.rise[start])
            computed: dict[str, Tensor] = {}  # method -> Q_B, shared by NAME and NAME+lock
            for name, method in self.methods.items():
                if method is None:
                    if window_b is None:
                        continue  # no GT: the GT row pools only the windows that have one
                    assert gt is not None  # window_b is a window of it
                    rotations = window_b.rotations
                    # Mixamo's own clip in its own world: its root path, its floor.
                    gt_y = float(window_b.offsets[0, 1]) + float(gt.rise[start])
                    _, root_shift, feet = self._feet(
                        pair.target_character, rotations, window_b.displacement,
                        window_b.offsets, gt_y, gt.tensors.floor_cm, contacts, source.fps,
                        lock=False,
                    )  # fmt: skip
                else:
                    base, lock = split_lock(name)
                    if base not in computed:
                        computed[base] = method(
                            RetargetRequest(window_a, source_character, target, offsets)
                        ).detach()
                    rotations, root_shift, feet = self._feet(
                        pair.target_character, computed[base].to(torch.float64), displacement,
                        offsets, root_y, source.tensors.floor_cm, contacts, source.fps, lock,
                    )  # fmt: skip
                result = self._evaluate(
                    pair, rotations, offsets, displacement, source.fps, window_b, start,
                    root_shift, feet, source_contacts,
                )  # fmt: skip
                method_windows[name].append(result)
        return PairResult(pair, source_windows, method_windows)
