"""glTF 2.0 (.glb, .gltf) skinned characters and animation clips.

A glTF file is in metres, Y up, characters facing +Z; we return cm (x 100). Quaternions in
the file are (x, y, z, w); ours are (w, x, y, z). The rig is the tree of nodes under the skins'
common root joint (mesh nodes excluded), parents first. Its bind pose (spec §0.1: identity
rest rotations) comes from the inverse bind matrices: with C = W_root · IBM_root (the node
pose's root world times its inverse bind matrix, the skin space's placement in the world),
joint j's bind world transform is B_j = C · IBM_j^-1; a node that is no skin joint (an end
site such as ``HeadTop_End``) takes B_parent times its own node transform. The rest vertices
are the glTF skinning formula evaluated in that pose, v = Σ_j w_j B_j IBM_j v_mesh, which
for these files is C · v_mesh. See ``rig`` for how world transforms become our local rotations.

Clips are sampled on a uniform grid at the keys' own rate (glTF stores no frame rate, only
float32 key times in seconds), with the sampler's interpolation (LINEAR, STEP, CUBICSPLINE).
The document layer (GLB, JSON, accessors) is ``_gltf_doc``; the writer, with pygltflib,
is ``gltf_write``.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np
import torch

from ..core import Character, Motion
from ..geometry import quat_normalize, quat_slerp
from ..rig import bind
from ..rig.canonical import strip_namespace
from ._gltf_doc import GltfFile, JsonObject, load_document

__all__ = ["CM_PER_METRE", "read_character", "read_motion", "clip_names"]

log = logging.getLogger(__name__)

CM_PER_METRE = 100.0  # glTF's unit is the metre (glTF 2.0 spec, §3.4)

_TRIANGLES = 4
# Key times are float32 seconds (about 1e-6 s apart near 20 s), so a rate measured over a
# clip's span is known to ~1e-6 relative: this close to an integer it is that integer (30 fps
# keys give 29.99999...). Tight enough to keep a BVH's 1 / 0.016667 = 59.9988 apart from 60.
_FPS_SNAP_REL = 2e-6
# A clip is sampled on a grid at its median key spacing; keys far sparser than that grid (a
# stray key time hours away) would allocate a frame array without bound, so they are refused.
_MAX_FRAMES_PER_KEY = 100


def _node_trs(node: JsonObject) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """A node's (translation, rotation xyzw, scale), or None when it gives a matrix."""
    if node.matrix is not None:
        return None
    return (
        np.asarray(node.translation or (0.0, 0.0, 0.0), dtype=np.float64),
        np.asarray(node.rotation or (0.0, 0.0, 0.0, 1.0), dtype=np.float64),
        np.asarray(node.scale or (1.0, 1.0, 1.0), dtype=np.float64),
    )


def _local_matrix(node: JsonObject) -> np.ndarray:
    trs = _node_trs(node)
    if trs is None:
        return np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T  # column-major
    return bind.trs_matrices(*trs)


def _parents(gltf: JsonObject) -> dict[int, int]:
    return {c: i for i, node in enumerate(gltf.nodes) for c in node.children or ()}


def _world_matrices(file: GltfFile, local: np.ndarray) -> np.ndarray:
    """(..., N, 4, 4) world transforms from (..., N, 4, 4) local ones of all N nodes.

    Raises:
        StarInputError: if a product overflows (finite but huge translations or scales).
    """
    gltf = file.gltf
    parents = _parents(gltf)
    children: dict[int, list[int]] = {}
    for c, p in parents.items():
        children.setdefault(p, []).append(c)
    roots = [i for i in range(len(gltf.nodes)) if i not in parents]
    world = local.copy()
    with np.errstate(over="ignore", invalid="ignore"):  # checked just below
        for i in bind.depth_first_order(roots, children):
            if i in parents:
                world[..., i, :, :] = world[..., parents[i], :, :] @ local[..., i, :, :]
    if not np.isfinite(world).all():
        raise file.error("node transforms overflow (translations or scales too large)")
    return world


@dataclass
class _Rig:
    """The rig's nodes (parents first), its skeleton and bind pose."""

    nodes: list[int]
    parents: list[int]
    bind_world: np.ndarray  # (J, 4, 4) file units
    inverse_bind: dict[int, list[tuple[int, np.ndarray]]]  # skin -> (node, IBM)


def _rig(file: GltfFile, rest_world: np.ndarray) -> _Rig:
    gltf = file.gltf
    parents = _parents(gltf)
    inverse_bind: dict[int, dict[int, np.ndarray]] = {}
    bind_of: dict[int, np.ndarray] = {}
    for s, skin in enumerate(gltf.skins):
        if skin.inverseBindMatrices is None:
            ibm = np.broadcast_to(np.eye(4), (len(skin.joints), 4, 4))
        else:
            ibm = file.accessor(skin.inverseBindMatrices, ("MAT4",))
            ibm = ibm.reshape(-1, 4, 4).transpose(0, 2, 1)
        if len(ibm) != len(skin.joints):
            raise file.error(
                f"skin {s}: {len(ibm)} inverse bind matrices, {len(skin.joints)} joints"
            )
        inverse_bind[s] = dict(zip(skin.joints, ibm, strict=True))
        for node, m in inverse_bind[s].items():
            bind_of.setdefault(node, m)
    if bind_of:
        tops = [n for n in bind_of if not _has_ancestor(n, bind_of, parents)]
    else:  # an animation-only file: the node named Hips is the root, its node pose the rest
        tops = [i for i, n in enumerate(gltf.nodes) if strip_namespace(n.name or "") == "Hips"]
    if len(tops) != 1:
        names = [gltf.nodes[t].name for t in tops]
        raise file.error(f"expected one skeleton root, found {len(tops)}: {names}")
    children = {i: [c for c in n.children or () if gltf.nodes[c].mesh is None]
                for i, n in enumerate(gltf.nodes)}  # fmt: skip
    nodes = bind.depth_first_order(tops, children)
    index = {n: j for j, n in enumerate(nodes)}
    if outside := [n for n in bind_of if n not in index]:
        raise file.error(f"skin joint node {outside[0]} is not in the skeleton under its root")
    root = tops[0]
    placement = rest_world[root] @ bind_of[root] if bind_of else np.eye(4)  # C
    bind_world = np.empty((len(nodes), 4, 4))
    try:
        for j, n in enumerate(nodes):
            if n in bind_of:
                bind_world[j] = placement @ np.linalg.inv(bind_of[n])
            elif j == 0:
                bind_world[j] = rest_world[n]
            else:
                p = index[parents[n]]
                bind_world[j] = (
                    bind_world[p] @ np.linalg.inv(rest_world[parents[n]]) @ rest_world[n]
                )
    except np.linalg.LinAlgError as err:
        raise file.error(f"node {n}: singular bind or rest transform ({err})") from err
    rig_parents = [-1] + [index[parents[n]] for n in nodes[1:]]
    ibm_lists = {s: list(m.items()) for s, m in inverse_bind.items()}
    return _Rig(nodes, rig_parents, bind_world, ibm_lists)


def _has_ancestor(node: int, members: dict[int, object], parents: dict[int, int]) -> bool:
    while node in parents:
        node = parents[node]
        if node in members:
            return True
    return False


def _rest(file: GltfFile) -> tuple[np.ndarray, _Rig]:
    if not file.gltf.nodes:
        raise file.error("no nodes, so no skeleton")
    local = np.stack([_local_matrix(n) for n in file.gltf.nodes])  # (N, 4, 4)
    rest_world = _world_matrices(file, local)
    return rest_world, _rig(file, rest_world)


def read_character(
    stream: BinaryIO, source: str | os.PathLike = "<stream>", *, canonical: bool = True
) -> Character:
    """A skinned character: every skinned mesh of the file merged, in its bind pose.

    Args:
        stream: the .glb or .gltf bytes.
        source: the file's path (external buffers are read beside it).
        canonical: fold onto the canonical 22 joints (weights of other joints go to their
            nearest canonical ancestor); False keeps the file's full rig.
    Returns:
        The character: world bind-pose vertices in cm, triangles, weights renormalised to
        sum to 1 per vertex. Meshes without a skin are skipped (logged).
    Raises:
        StarInputError: for an unreadable or malformed file, no skinned mesh, a non-triangle
            primitive, or (canonical) a missing canonical joint.
    """
    source = Path(source)
    file = load_document(stream, source)
    gltf = file.gltf
    if not any(n.mesh is not None and n.skin is not None for n in gltf.nodes):
        raise file.error("no skinned mesh")
    _, rig = _rest(file)
    rig_index = {n: j for j, n in enumerate(rig.nodes)}
    vertices, faces, weights = [], [], []
    count = 0
    for node in gltf.nodes:
        if node.mesh is None:
            continue
        if node.skin is None:
            log.info("%s: mesh node %r has no skin; skipped", source, node.name)
            continue
        joints = gltf.skins[node.skin].joints
        ibm = dict(rig.inverse_bind[node.skin])
        # Per skin joint: B_j · IBM_j, the bind-pose skinning matrix of the glTF formula.
        bone = np.stack([rig.bind_world[rig_index[n]] @ ibm[n] for n in joints])
        to_rig = np.asarray([rig_index[n] for n in joints])
        for k, prim in enumerate(gltf.meshes[node.mesh].primitives):
            where = f"mesh {gltf.meshes[node.mesh].name!r} primitive {k}"
            if (prim.mode if prim.mode is not None else _TRIANGLES) != _TRIANGLES:
                raise file.error(f"{where}: mode {prim.mode}, only triangles are supported")
            attrs = prim.attributes
            if attrs.POSITION is None or attrs.JOINTS_0 is None or attrs.WEIGHTS_0 is None:
                raise file.error(f"{where}: needs POSITION, JOINTS_0 and WEIGHTS_0")
            v = file.accessor(attrs.POSITION, ("VEC3",))
            w_full = np.zeros((len(v), len(rig.nodes)))
            skin_w = np.zeros((len(v), len(joints)))
            for jn, wn in (("JOINTS_0", "WEIGHTS_0"), ("JOINTS_1", "WEIGHTS_1")):
                if getattr(attrs, jn, None) is None:
                    continue
                if getattr(attrs, wn, None) is None:
                    raise file.error(f"{where}: {jn} without {wn}")
                jidx = file.accessor(getattr(attrs, jn), ("VEC4",))
                wv = file.accessor(getattr(attrs, wn), ("VEC4",))
                if (
                    jidx.dtype.kind != "i"
                    or len(jidx) != len(v)
                    or len(wv) != len(v)
                    or jidx.min() < 0
                    or jidx.max() >= len(joints)
                ):
                    raise file.error(f"{where}: {jn}/{wn} do not match the vertices or skin")
                np.add.at(skin_w, (np.arange(len(v))[:, None], jidx), wv)
            np.add.at(w_full.T, to_rig, skin_w.T)
            matrices = np.einsum("vj,jab->vab", skin_w, bone)  # (V, 4, 4)
            world = np.einsum("vab,vb->va", matrices[:, :3, :3], v) + matrices[:, :3, 3]
            sums = skin_w.sum(axis=1, keepdims=True)
            if (sums <= 0).any():
                raise file.error(f"{where}: {int((sums <= 0).sum())} vertices have no weight")
            vertices.append(world / sums * CM_PER_METRE)  # the skin formula with sum(w) = 1
            weights.append(w_full / sums)
            if prim.indices is None:
                tri = np.arange(len(v))
            else:
                tri = file.accessor(prim.indices, ("SCALAR",)).reshape(-1)
            if tri.dtype.kind != "i" or len(tri) % 3 or (tri.size and tri.max() >= len(v)):
                raise file.error(f"{where}: indices are not triangles over its vertices")
            faces.append(tri.reshape(-1, 3) + count)
            count += len(v)
    if not vertices:
        raise file.error("the skinned meshes have no primitives")
    try:
        skeleton, _ = bind.bind_skeleton(
            _joint_names(gltf, rig), rig.parents, rig.bind_world, CM_PER_METRE
        )
        character = Character(
            source.name.split(".")[0],
            skeleton,
            np.concatenate(vertices),
            np.concatenate(faces),
            np.concatenate(weights),
            {"source_unit": "m"},
        )
    except ValueError as err:  # core's checks: duplicate joint names, non-finite values
        raise file.error(f"malformed character: {err}") from err
    return bind.fold_character(character, source) if canonical else character


def clip_names(stream: BinaryIO, source: str | os.PathLike = "<stream>") -> list[str]:
    """The names of the file's animations, in file order (unnamed ones as "animation<k>")."""
    file = load_document(stream, Path(source))
    return [a.name or f"animation{k}" for k, a in enumerate(file.gltf.animations)]


def _frame_times(file: GltfFile, animation: JsonObject) -> tuple[np.ndarray, float]:
    inputs = [file.accessor(s.input, ("SCALAR",)).reshape(-1) for s in animation.samplers]
    if not inputs or not all(len(t) for t in inputs):
        raise file.error(f"animation {animation.name!r} has no keys")
    keys = np.unique(np.concatenate(inputs))
    start, stop = float(keys[0]), float(keys[-1])
    if len(keys) == 1:
        return keys, 30.0  # a one-key pose: any rate describes it; glTF players use 30
    num_frames = round((stop - start) / float(np.median(np.diff(keys)))) + 1
    if num_frames > _MAX_FRAMES_PER_KEY * len(keys):
        raise file.error(
            f"animation {animation.name!r}: its {len(keys)} key times span {num_frames} frames"
            " at their median spacing (not a sampled clip)"
        )
    fps = (num_frames - 1) / (stop - start)  # from the whole span: float32 noise / duration
    if abs(fps - round(fps)) < _FPS_SNAP_REL * fps:
        fps = float(round(fps))
    return np.minimum(start + np.arange(num_frames) / fps, stop), fps


def _sample(file: GltfFile, sampler: JsonObject, path: str, times: np.ndarray):
    """Values of one sampler at ``times``: (T, 3) or (T, 4) xyzw."""
    keys = file.accessor(sampler.input, ("SCALAR",)).reshape(-1)
    values = file.accessor(sampler.output, ("VEC4",) if path == "rotation" else ("VEC3",))
    mode = sampler.interpolation or "LINEAR"
    cubic = mode == "CUBICSPLINE"
    if len(values) != len(keys) * (3 if cubic else 1):
        raise file.error(f"sampler has {len(keys)} keys but {len(values)} values")
    if cubic:
        tangent_in, values, tangent_out = values[0::3], values[1::3], values[2::3]
    k = np.clip(np.searchsorted(keys, times, side="right") - 1, 0, len(keys) - 1)
    k1 = np.minimum(k + 1, len(keys) - 1)
    dt = keys[k1] - keys[k]
    s = np.clip(np.divide(times - keys[k], dt, out=np.zeros_like(times), where=dt > 0), 0, 1)
    if mode == "STEP":
        out = values[k]
    elif cubic:
        s2, s3 = s * s, s * s * s
        out = (
            (2 * s3 - 3 * s2 + 1)[:, None] * values[k]
            + ((s3 - 2 * s2 + s) * dt)[:, None] * tangent_out[k]
            + (-2 * s3 + 3 * s2)[:, None] * values[k1]
            + ((s3 - s2) * dt)[:, None] * tangent_in[k1]
        )
    elif mode == "LINEAR":
        if path == "rotation":
            q0, q1 = torch.from_numpy(values[k]), torch.from_numpy(values[k1])
            return quat_slerp(q0, q1, torch.from_numpy(s)).numpy()
        out = (1 - s)[:, None] * values[k] + s[:, None] * values[k1]
    else:
        raise file.error(f"unknown interpolation {mode!r}")
    if path == "rotation":
        return quat_normalize(torch.from_numpy(np.ascontiguousarray(out))).numpy()
    return out


def read_motion(
    stream: BinaryIO, source: str | os.PathLike = "<stream>", *, clip: int | str = 0
) -> Motion:
    """One animation clip on the file's full rig (fold it with ``rig.to_canonical``).

    Args:
        stream: the .glb or .gltf bytes.
        source: the file's path.
        clip: the animation's index or name (see ``clip_names``).
    Returns:
        The clip sampled uniformly from its first key to its last at the keys' rate; local
        rotations relative to the bind pose, root world positions in cm; named after the clip.
    Raises:
        StarInputError: for an unreadable file, an unknown clip, or a malformed animation.
    """
    source = Path(source)
    file = load_document(stream, source)
    gltf = file.gltf
    names = [a.name or f"animation{k}" for k, a in enumerate(gltf.animations)]
    clip = bind.clip_index(clip, names, "animation", file.error)
    animation = gltf.animations[clip]
    _, rig = _rest(file)
    times, fps = _frame_times(file, animation)
    num_frames = len(times)
    trs = [_node_trs(n) for n in gltf.nodes]
    tracks = {
        i: [np.broadcast_to(x, (num_frames,) + x.shape).copy() for x in t]
        for i, t in enumerate(trs)
        if t is not None
    }
    slot = {"translation": 0, "rotation": 1, "scale": 2}
    for channel in animation.channels:
        node, path = channel.target.node, channel.target.path
        if path not in slot or node is None:
            continue  # morph-target weights and pointer extensions do not move joints
        if node not in tracks:
            raise file.error(f"animated node {node} is given by a matrix")
        sampler = animation.samplers[channel.sampler]
        tracks[node][slot[path]] = _sample(file, sampler, path, times)
    local = np.empty((num_frames, len(gltf.nodes), 4, 4))
    for i, node in enumerate(gltf.nodes):
        local[:, i] = bind.trs_matrices(*tracks[i]) if i in tracks else _local_matrix(node)
    world = _world_matrices(file, local)[:, rig.nodes]  # (T, J, 4, 4)
    try:
        skeleton, bind_rotations = bind.bind_skeleton(
            _joint_names(gltf, rig), rig.parents, rig.bind_world, CM_PER_METRE
        )
        return bind.rig_motion(skeleton, bind_rotations, world, CM_PER_METRE, fps, names[clip])
    except ValueError as err:  # core's checks: duplicate joint names, non-finite values
        raise file.error(f"malformed animation: {err}") from err


def _joint_names(gltf: JsonObject, rig: _Rig) -> list[str]:
    return [gltf.nodes[n].name or f"node{n}" for n in rig.nodes]
