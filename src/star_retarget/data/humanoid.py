"""Parametric humanoid characters on the canonical skeleton, built by our own code.

A ``HumanoidBuild`` (stature, proportions, girth, belly) gives a canonical 22-joint bind
skeleton in T-pose (cm, Y up, facing +Z, left = +X, feet on y = 0) and a closed skinned mesh:
one tube per body chain (torso, neck and head, clavicles, arms with hands, legs, feet) with
elliptical rings and rounded caps. Skinning is smooth: every ring carries the weights of the
bone it lies on, blended linearly to 50/50 at each joint over a blend length, so the
part of each vertex (argmax, Decision 4) is the bone it lies on.

Used by ``star demo`` and by the tests: it needs no data files.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import CANONICAL_JOINTS, Character, Skeleton

__all__ = [
    "HumanoidBuild",
    "SLIM",
    "STOUT",
    "hand_contact_cm",
    "humanoid_skeleton",
    "make_humanoid",
]

_NUM_JOINTS = len(CANONICAL_JOINTS)
_RING_SEGMENTS = 14  # vertices per ring
_CAP_RINGS = 3  # rings per rounded cap, before the pole
# Fixed proportions, fractions of stature (the build's parameters set the others).
_ANKLE_HEIGHT = 0.045
_HIP_DROP = 0.04  # Hips joint above the UpLeg joints
_NECK = 0.05
_HEAD_RADIUS = 0.06  # times the build's head scale
_ARM_RADIUS = 0.03  # at the shoulder, times girth
_BLEND = 0.35  # blend length at a joint, as a fraction of the shorter adjacent bone


def _trunk_fraction(build: HumanoidBuild) -> float:
    """Hips to neck, fraction of stature: what ankle, leg, hip drop, neck and head leave."""
    return 1.0 - _ANKLE_HEIGHT - build.leg - _HIP_DROP - _NECK - 2 * _HEAD_RADIUS * build.head


@dataclass(frozen=True)
class HumanoidBuild:
    """Proportions of a parametric humanoid.

    Lengths are fractions of ``stature_cm`` so that one build scales to any size; the
    defaults give an average adult.

    Attributes:
        name: the character's name.
        stature_cm: floor to top of the head in the bind pose, cm.
        leg: hip joint (UpLeg) to ankle, fraction of stature.
        arm: shoulder joint (Arm) to wrist, fraction of stature.
        shoulder_width: distance between the two Arm joints, fraction of stature.
        hip_width: distance between the two UpLeg joints, fraction of stature.
        girth: scale of every limb radius (1 = average).
        torso_width: scale of the torso's left-right radius.
        torso_depth: scale of the torso's front-back radius.
        belly: belly bulge forward at the waist, fraction of stature.
        head: scale of the head radius.
    """

    name: str
    stature_cm: float = 175.0
    leg: float = 0.46
    arm: float = 0.33
    shoulder_width: float = 0.2
    hip_width: float = 0.11
    girth: float = 1.0
    torso_width: float = 1.0
    torso_depth: float = 1.0
    belly: float = 0.0
    head: float = 1.0

    def __post_init__(self) -> None:
        for name in ("stature_cm", "leg", "arm", "shoulder_width", "hip_width", "girth"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("torso_width", "torso_depth", "head"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0 <= self.belly < 0.2:
            raise ValueError(f"belly must be in [0, 0.2), got {self.belly}")
        if _trunk_fraction(self) < 0.15:
            raise ValueError(f"leg {self.leg} and head {self.head} leave no room for the torso")


# The demo's two characters: a tall slim adult and a short, round one with long arms.
SLIM = HumanoidBuild("Slim", stature_cm=180.0, leg=0.48, girth=0.85, torso_width=0.9)
STOUT = HumanoidBuild(
    "Stout",
    stature_cm=125.0,
    leg=0.34,
    arm=0.4,
    shoulder_width=0.22,
    hip_width=0.15,
    girth=1.6,
    torso_width=1.45,
    torso_depth=1.3,
    belly=0.08,
    head=1.25,
)


@dataclass(frozen=True)
class _Lengths:
    """Every bind-pose length of a build, cm (derived once, used by skeleton and mesh)."""

    ankle_y: float
    toe_y: float
    toe_forward: float
    toe_tip: float
    thigh: float
    shin: float
    hip_drop: float
    hip_half: float
    spine: tuple[float, float, float, float]  # Hips->Spine->Spine1->Spine2->Neck
    neck: float
    head_radius: float
    clavicle_up: float
    clavicle_out: float
    shoulder_half: float
    upper_arm: float
    forearm: float
    hand: float


def _lengths(build: HumanoidBuild) -> _Lengths:
    s = build.stature_cm
    leg = build.leg * s
    # The spine takes what stature leaves after legs, neck and head, in fixed ratios.
    a, b, c, d = (_trunk_fraction(build) * s * r for r in (0.2, 0.2, 0.25, 0.35))
    return _Lengths(
        ankle_y=_ANKLE_HEIGHT * s,
        toe_y=0.015 * s,
        toe_forward=0.08 * s,
        toe_tip=0.05 * s,
        thigh=0.5 * leg,
        shin=0.5 * leg,
        hip_drop=_HIP_DROP * s,
        hip_half=0.5 * build.hip_width * s,
        spine=(a, b, c, d),
        neck=_NECK * s,
        head_radius=_HEAD_RADIUS * s * build.head,
        clavicle_up=0.8 * d,
        clavicle_out=0.02 * s,
        shoulder_half=0.5 * build.shoulder_width * s,
        upper_arm=0.53 * build.arm * s,
        forearm=0.47 * build.arm * s,
        hand=0.1 * s,
    )


def humanoid_skeleton(build: HumanoidBuild) -> Skeleton:
    """The canonical bind skeleton of a build: T-pose, facing +Z, toes on the floor side.

    Returns:
        a canonical ``Skeleton``; ``offsets_cm[0]`` is the hips' world rest position
        (0, hip height, 0), cm.
    """
    n = _lengths(build)
    hip_y = n.ankle_y + n.thigh + n.shin + n.hip_drop
    offsets = np.zeros((_NUM_JOINTS, 3))
    offsets[0] = (0.0, hip_y, 0.0)
    for j, length in zip((1, 2, 3, 4), n.spine, strict=True):
        offsets[j] = (0.0, length, 0.0)
    offsets[5] = (0.0, n.neck, 0.0)
    for side, (up_leg, arm) in ((1.0, (6, 14)), (-1.0, (10, 18))):
        offsets[up_leg] = (side * n.hip_half, -n.hip_drop, 0.0)
        offsets[up_leg + 1] = (0.0, -n.thigh, 0.0)
        offsets[up_leg + 2] = (0.0, -n.shin, 0.0)
        offsets[up_leg + 3] = (0.0, n.toe_y - n.ankle_y, n.toe_forward)
        offsets[arm] = (side * n.clavicle_out, n.clavicle_up, 0.0)
        offsets[arm + 1] = (side * (n.shoulder_half - n.clavicle_out), 0.0, 0.0)
        offsets[arm + 2] = (side * n.upper_arm, 0.0, 0.0)
        offsets[arm + 3] = (side * n.forearm, 0.0, 0.0)
    return Skeleton.canonical(offsets)


def hand_contact_cm(build: HumanoidBuild) -> tuple[float, float]:
    """Where a build's hands touch in a clap: (distance beyond the wrist, half thickness), cm.

    The contact point is at 60 % of the hand, where the flat hand's radius is 0.56 of the arm
    radius (``make_humanoid``'s hand profile) and its thickness is that radius / sqrt(2).
    """
    n = _lengths(build)
    arm_r = _ARM_RADIUS * build.stature_cm * build.girth
    return 0.6 * n.hand, 0.56 * arm_r / np.sqrt(2.0)


def _chain_weights(arcs: np.ndarray, bounds: list[float], owners: list[int]) -> np.ndarray:
    """Ring skinning weights along a chain of bones, blended at each joint.

    Args:
        arcs: (K,) arc length of each ring along the chain, cm.
        bounds: at least two arc lengths, ascending: the joints between consecutive owners.
        owners: len(bounds) + 1 joint indices; arcs up to bounds[0] belong to owners[0],
            arcs in (bounds[0], bounds[1]] to owners[1], and so on.
    Returns:
        (K, 22) weights, rows summing to 1. At a joint the two bones share 50/50; the
        other bone's share falls linearly to 0 over ``_BLEND`` times the shorter finite
        bone beside the joint, so no ring is within reach of two joints.
    """
    spans = np.diff(bounds)
    weights = np.zeros((len(arcs), _NUM_JOINTS))
    for k, arc in enumerate(arcs):
        i = int(np.searchsorted(bounds, arc))  # the ring lies on owners[i]'s bone
        weights[k, owners[i]] = 1.0
        for b, other in ((i - 1, i - 1), (i, i + 1)):  # the joints below and above the ring
            if not 0 <= b < len(bounds):
                continue
            blend = _BLEND * spans[max(b - 1, 0) : b + 1].min()
            share = 0.5 * max(0.0, 1.0 - abs(arc - bounds[b]) / blend)
            weights[k, owners[i]] -= share
            weights[k, owners[other]] += share
    return weights


def _tube(
    centers: np.ndarray, radii: np.ndarray, side: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A closed tube through elliptical rings, with a rounded cap and a pole at each end.

    Args:
        centers: (K, 3) ring centres, cm, K >= 2, consecutive centres distinct.
        radii: (K, 2) ring radii along ``side`` and along tangent x side, cm.
        side: (3,) a direction not parallel to the tube; the rings' first axis.
        weights: (K, 22) skinning weights of each ring (caps copy the end rings).
    Returns:
        vertices (V, 3) cm, faces (F, 3) counter-clockwise seen from outside (local
        indices), weights (V, 22).
    """
    tangents = np.gradient(centers, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    # Caps: rings shrinking on a quarter ellipse whose depth is the end ring's mean radius.
    angles = np.linspace(0.0, 0.5 * np.pi, _CAP_RINGS + 2)[1:-1]
    start, end = [], []
    for k, sign, out in ((0, -1.0, start), (-1, 1.0, end)):
        depth = radii[k].mean()
        for a in angles:
            out.append((centers[k] + sign * depth * np.sin(a) * tangents[k], radii[k] * np.cos(a)))
    rings = [*reversed(start), *zip(centers, radii, strict=True), *end]
    ring_tangents = [tangents[0]] * _CAP_RINGS + list(tangents) + [tangents[-1]] * _CAP_RINGS
    ring_weights = [weights[0]] * _CAP_RINGS + list(weights) + [weights[-1]] * _CAP_RINGS
    theta = np.linspace(0.0, 2 * np.pi, _RING_SEGMENTS, endpoint=False)
    vertices = []
    for (center, (r1, r2)), t in zip(rings, ring_tangents, strict=True):
        n1 = side - (side @ t) * t
        n1 /= np.linalg.norm(n1)
        n2 = np.cross(t, n1)  # (t, n1, n2) right-handed: increasing theta is CCW about t
        vertices.append(
            center + r1 * np.cos(theta)[:, None] * n1 + r2 * np.sin(theta)[:, None] * n2
        )
    num_rings, s = len(rings), _RING_SEGMENTS
    first_pole = centers[0] - radii[0].mean() * tangents[0]
    last_pole = centers[-1] + radii[-1].mean() * tangents[-1]
    vertices = np.concatenate([*vertices, first_pole[None], last_pole[None]])
    i = np.arange(s)
    faces = []
    for k in range(num_rings - 1):
        a, b = k * s + i, k * s + (i + 1) % s
        c, d = (k + 1) * s + (i + 1) % s, (k + 1) * s + i
        faces += [np.stack((a, b, c), 1), np.stack((a, c, d), 1)]
    p0, p1 = num_rings * s, num_rings * s + 1
    faces.append(np.stack((np.full(s, p0), (i + 1) % s, i), 1))
    last = (num_rings - 1) * s
    faces.append(np.stack((np.full(s, p1), last + i, last + (i + 1) % s), 1))
    vertex_weights = np.concatenate(
        [np.repeat(np.asarray(ring_weights), s, axis=0), ring_weights[:1], ring_weights[-1:]]
    )
    return vertices, np.concatenate(faces), vertex_weights


def _samples(start: float, stop: float, step_cm: float) -> np.ndarray:
    """Ring arcs from start to stop, at most step_cm apart, both ends included."""
    return np.linspace(start, stop, max(2, int(np.ceil((stop - start) / step_cm)) + 1))


def make_humanoid(build: HumanoidBuild) -> Character:
    """A closed, smoothly skinned character of a build, on its canonical bind skeleton.

    Returns:
        a ``Character`` whose ``rest_vertices_cm`` are in world (feet on y = 0), with
        every one of the 22 joints owning vertices.
    """
    skeleton = humanoid_skeleton(build)
    n = _lengths(build)
    s, g = build.stature_cm, build.girth
    p = skeleton.rest_positions_cm
    step = 0.025 * s  # ring spacing
    x_axis, y_axis, z_axis = np.eye(3)
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    # Torso: from the crotch up to the neck, rings in the XZ plane; the belly bulges forward.
    # The chest ends where the arms start, whatever the build, so a T-pose never intersects.
    thigh_r, arm_r = 0.055 * s * g, _ARM_RADIUS * s * g
    chest = n.shoulder_half - 0.9 * arm_r
    bottom, top = p[6, 1] - 0.3 * thigh_r, p[4, 1]
    ys = _samples(bottom, top, step)
    heights = [bottom, p[0, 1], p[1, 1], p[2, 1], p[3, 1], top]
    hips = (n.hip_half + 0.6 * thigh_r) * build.torso_width
    half_x = [hips, 1.1 * hips, hips, max(chest, 0.8 * hips), chest, 0.5 * chest]
    rx = np.interp(ys, heights, half_x)
    rz = np.interp(ys, heights, [0.07, 0.075, 0.065, 0.065, 0.07, 0.05]) * s * build.torso_depth
    waist = 0.5 * (p[1, 1] + p[2, 1])
    bulge = build.belly * s * np.exp(-(((ys - waist) / (0.5 * (p[3, 1] - p[0, 1]))) ** 2))
    centers = np.stack((np.zeros_like(ys), ys, 0.5 * bulge), axis=1)
    radii = np.stack((rx, rz + 0.5 * bulge), axis=1)
    weights = _chain_weights(ys, [p[1, 1], p[2, 1], p[3, 1]], [0, 1, 2, 3])
    parts.append(_tube(centers, radii, x_axis, weights))

    # Neck and head: up from the neck joint; the head is a ring profile of a sphere.
    neck_r = 0.03 * s * g
    r_head = n.head_radius
    head_center = p[5, 1] + 0.9 * r_head
    ys = np.concatenate(
        (
            _samples(p[4, 1], p[5, 1], step)[:-1],
            head_center + r_head * np.cos(np.linspace(2.4, 0.5, 7)),
        )
    )
    ring_r = np.where(
        ys <= p[5, 1],
        neck_r,
        np.sqrt(np.clip(r_head**2 - (ys - head_center) ** 2, neck_r**2, None)),
    )
    centers = np.stack((np.zeros_like(ys), ys, 0.1 * (ys > p[5, 1]) * r_head), axis=1)
    weights = _chain_weights(ys - p[4, 1], [0.0, n.neck], [3, 4, 5])
    parts.append(_tube(centers, np.stack((ring_r, 0.95 * ring_r), 1), x_axis, weights))

    for side, (up_leg, shoulder) in ((1.0, (6, 14)), (-1.0, (10, 18))):
        # Clavicle: a short tube from the shoulder joint out to the arm joint.
        clav = p[shoulder + 1] - p[shoulder]
        arcs = _samples(0.0, np.linalg.norm(clav), step)
        centers = p[shoulder] + arcs[:, None] * clav / np.linalg.norm(clav)
        weights = _chain_weights(arcs, [0.0, arcs[-1]], [3, shoulder, shoulder + 1])
        parts.append(_tube(centers, np.full((len(arcs), 2), arm_r), z_axis, weights))

        # Arm: shoulder joint to the finger tips; the hand is flat (thin along Y).
        bounds = [0.0, n.upper_arm, n.upper_arm + n.forearm]
        arcs = _samples(0.0, bounds[-1] + n.hand, step)
        centers = p[shoulder + 1] + side * arcs[:, None] * x_axis
        radius = np.interp(arcs, [0.0, bounds[1], bounds[2], bounds[2] + 0.5 * n.hand, arcs[-1]],
                           [arm_r, 0.8 * arm_r, 0.6 * arm_r, 0.6 * arm_r, 0.4 * arm_r])  # fmt: skip
        flat = np.where(arcs > bounds[2], 2.0, 1.0)  # hand: twice as wide (Z) as thick (Y)
        radii = np.stack((radius * np.sqrt(flat), radius / np.sqrt(flat)), axis=1)
        weights = _chain_weights(arcs, bounds, [shoulder, shoulder + 1, shoulder + 2, shoulder + 3])
        parts.append(_tube(centers, radii, z_axis, weights))

        # Leg: hip joint down to the ankle.
        bounds = [0.0, n.thigh]
        arcs = _samples(0.0, n.thigh + n.shin, step)
        centers = p[up_leg] - arcs[:, None] * y_axis
        radius = np.interp(arcs, [0.0, n.thigh, arcs[-1]], [thigh_r, 0.65 * thigh_r, 0.5 * thigh_r])
        weights = _chain_weights(arcs, bounds, [0, up_leg, up_leg + 1])
        parts.append(_tube(centers, np.stack((radius, radius), 1), x_axis, weights))

        # Foot: ankle to toe tip, along +Z, flat (wide along X, low along Y).
        toe = p[up_leg + 3] - p[up_leg + 2]
        length = np.linalg.norm(toe)
        arcs = _samples(0.0, length + n.toe_tip, 0.5 * step)
        direction = np.array([0.0, 0.0, 1.0])
        centers = p[up_leg + 2] + np.minimum(arcs, length)[:, None] * toe / length
        centers += np.maximum(arcs - length, 0.0)[:, None] * direction
        foot_r = 0.5 * thigh_r
        centers[:, 1] = np.maximum(centers[:, 1] - 0.3 * foot_r, 0.6 * foot_r)
        weights = _chain_weights(arcs, [0.0, length], [up_leg + 1, up_leg + 2, up_leg + 3])
        radii = np.stack((np.full_like(arcs, 0.8 * foot_r), np.full_like(arcs, 0.6 * foot_r)), 1)
        parts.append(_tube(centers, radii, x_axis, weights))

    vertices, faces, weights, count = [], [], [], 0
    for v, f, w in parts:
        vertices.append(v)
        faces.append(f + count)
        weights.append(w)
        count += len(v)
    return Character(
        build.name,
        skeleton,
        np.concatenate(vertices),
        np.concatenate(faces),
        np.concatenate(weights),
        metadata={"generator": "star_retarget.data.humanoid", "build": repr(build)},
    )
