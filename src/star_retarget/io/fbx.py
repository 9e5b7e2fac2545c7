"""FBX (binary 7.x, Mixamo) skinned characters and animation clips, through ufbx.

ufbx (a dependency of the default install) parses the file, evaluates FBX's transform stack
(pre/post rotations, pivots, rotation orders) and converts the scene to our axes and unit at
load (right-handed, Y up, centimetres; Mixamo files already are, ``UnitScaleFactor`` 1 =
cm). The rig is the tree of skeleton (LimbNode) nodes under its one top bone, parents first.
Its bind pose comes from the skin clusters (``bind_to_world``, the bone's world transform
when the mesh was bound), else from the file's bind pose, else, for animation-only files,
from the nodes' own rest transforms (Mixamo clips store the T-pose there). Rest vertices are
the skin formula at the bind pose, v = Σ_j w_j bind_to_world_j · geometry_to_bone_j ·
v_mesh. See ``rig`` for the conversion to identity-rest local rotations.

ufbx 0.0.5's Python lists return elements without taking a reference (each ``list[i]``
steals one from ufbx's wrapper cache, which then crashes the interpreter once the wrapper
is freed), so every element is fetched through ``_Scene.items`` exactly once, and the extra
references are dropped only after the scene is freed. That is not enough: an element still
referenced elsewhere when the scene is freed (by a traceback's frames after an error, for
example) crashes the process later (seen: ``star inspect`` on an animation-only FBX, exit
139). So every ufbx call runs in a short-lived child process (``_fbx_child``) that sends back
plain arrays; nothing of ufbx ever reaches the caller's process. A child does no torch
work: the rig conversion (``rig``) runs in the caller.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from ..core import Character, Motion
from ..errors import StarDependencyError, StarInputError
from ..rig import bind
from ._fbx_child import isolated
from ._limits import MAX_ABS_CM, check_finite_cm

__all__ = ["FbxLook", "read_character", "read_look", "read_motion", "clip_names", "default_clip"]

_CM = 0.01  # our unit in metres, ufbx's target_unit_meters


def _ufbx() -> Any:
    try:
        import ufbx
    except ImportError as err:
        raise StarDependencyError("ufbx", None) from err
    return ufbx


def _matrix(m: Any) -> np.ndarray:
    """A ufbx affine Matrix (columns c0..c3) as a (4, 4) column-vector matrix."""
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = m.c0, m.c1, m.c2, m.c3
    return out


class _Scene:
    """A loaded ufbx scene with reference-safe element access; use as a context manager."""

    def __init__(self, data: bytes, source: Path, **options: Any) -> None:
        """Load the scene in our axes and unit; ``options`` are further ufbx ``LoadOpts``."""
        ufbx = _ufbx()
        self.source, self.ufbx, self._refs = source, ufbx, []
        try:
            self.scene = ufbx.load_memory(
                data,
                target_axes=ufbx.axes_right_handed_y_up,
                target_unit_meters=_CM,
                **options,
            )
        except ufbx.UfbxError as err:
            cause = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise StarInputError(source, f"not a readable FBX file: {cause}") from err
        self.nodes = self.items(self.scene.nodes)

    def items(self, sequence: Any) -> list[Any]:
        """Every element of a ufbx list, fetched once, with the reference ufbx forgets."""
        out = [sequence[i] for i in range(len(sequence))]
        self._refs.extend(out)
        return out

    def error(self, cause: str) -> StarInputError:
        return StarInputError(self.source, cause)

    def __enter__(self) -> _Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.scene.free()
        self._refs.clear()  # only now: ufbx's cache must not outlive its wrappers


class _Rig:
    """The skeleton nodes (parents first), their parents and bind world transforms (cm)."""

    def __init__(self, scene: _Scene) -> None:
        bone_type = scene.ufbx.ElementType.BONE
        is_bone = [n.attrib_type == bone_type for n in scene.nodes]
        ids = {n.element_id: i for i, n in enumerate(scene.nodes)}
        parent = {
            i: ids[n.parent.element_id] for i, n in enumerate(scene.nodes) if n.parent is not None
        }
        tops = [i for i, b in enumerate(is_bone) if b and not (i in parent and is_bone[parent[i]])]
        if len(tops) != 1:
            names = [scene.nodes[i].name for i in tops]
            raise scene.error(f"expected one skeleton root bone, found {len(tops)}: {names}")
        children: dict[int, list[int]] = {}
        for c, p in sorted(parent.items()):
            if is_bone[c]:
                children.setdefault(p, []).append(c)
        self.nodes = bind.depth_first_order(tops, children)
        index = {n: j for j, n in enumerate(self.nodes)}
        self.parents = [-1] + [index[parent[n]] for n in self.nodes[1:]]
        self.names = [scene.nodes[n].name for n in self.nodes]
        self.above_root = _matrix(scene.nodes[parent[tops[0]]].node_to_world)
        known: dict[int, np.ndarray] = {}
        for cluster in scene.items(scene.scene.skin_clusters):
            if cluster.bone_node is not None:
                known.setdefault(ids[cluster.bone_node.element_id], _matrix(cluster.bind_to_world))
        for pose in scene.items(scene.scene.poses):
            if pose.is_bind_pose:
                for bone in scene.items(pose.bone_poses):
                    known.setdefault(ids[bone.bone_node.element_id], _matrix(bone.bone_to_world))
        self.bind_world = np.empty((len(self.nodes), 4, 4))
        for j, n in enumerate(self.nodes):
            if n in known:
                self.bind_world[j] = known[n]
            elif j == 0:
                self.bind_world[j] = _matrix(scene.nodes[n].node_to_world)
            else:
                local = _matrix(scene.nodes[n].node_to_parent)
                self.bind_world[j] = self.bind_world[self.parents[j]] @ local


def read_character(
    stream: BinaryIO, source: str | os.PathLike = "<stream>", *, canonical: bool = True
) -> Character:
    """A skinned character: every skinned mesh of the file merged, in its bind pose.

    Args:
        stream: the .fbx bytes.
        source: the file's path, for messages.
        canonical: fold onto the canonical 22 joints (weights of other joints go to their
            nearest canonical ancestor); False keeps the file's full rig.
    Returns:
        The character: world bind-pose vertices in cm, triangulated faces, weights summing to
        1 per vertex. Meshes without a skin deformer are skipped.
    Raises:
        StarDependencyError: if ufbx is not installed.
        StarInputError: for an unreadable file, no skinned mesh, or (canonical) a missing
            canonical joint.
    """
    return read_look(stream, source, canonical=canonical).character


@dataclass(frozen=True, eq=False)
class FbxLook:
    """A skinned FBX character with its materials (what a GLB written from it keeps).

    Attributes:
        character: as ``read_character``.
        materials: per material of the scene, in scene order: ``name``, ``base_color``
            (RGBA, the FBX diffuse colour), ``metallic`` and ``roughness`` (ufbx's PBR view).
        face_materials: (F,) int64 index into ``materials`` of each face, -1 for none.
    """

    character: Character
    materials: tuple[dict[str, Any], ...]
    face_materials: np.ndarray


def read_look(
    stream: BinaryIO, source: str | os.PathLike = "<stream>", *, canonical: bool = True
) -> FbxLook:
    """``read_character``'s character with the materials of its faces (one parse).

    Raises:
        StarDependencyError: if ufbx is not installed.
        StarInputError: as ``read_character``.
    """
    source = Path(source)
    names, parents, bind_world, vertices, faces, weights, unit_m, materials, face_materials = (
        _isolated(_parse_character, stream.read(), source)
    )
    check_finite_cm(source, "bind pose", bind_world)
    skeleton, _ = bind.bind_skeleton(names, parents, bind_world, 1.0)
    character = Character(
        source.name.split(".")[0],
        skeleton,
        vertices,
        faces,
        weights,
        {"source_unit": f"{unit_m:g} m"},
    )
    if canonical:
        character = bind.fold_character(character, source)
    return FbxLook(character, tuple(materials), face_materials)


def _material(material: Any) -> dict[str, Any]:
    """A ufbx material as plain values (colours in [0, 1])."""
    pbr = material.pbr
    return {
        "name": str(material.name),
        "base_color": [float(x) for x in material.fbx.diffuse_color.value_vec4],
        "metallic": float(pbr.metalness.value_vec4[0]),
        "roughness": float(pbr.roughness.value_vec4[0]),
    }


def _parse_character(data: bytes, source: Path) -> tuple[Any, ...]:
    """In the child: the rig and every skinned mesh merged, as plain arrays."""
    with _Scene(data, source) as scene:
        rig = _Rig(scene)
        ids = {n.element_id: i for i, n in enumerate(scene.nodes)}
        rig_index = {n: j for j, n in enumerate(rig.nodes)}
        vertices, faces, weights, face_materials = [], [], [], []
        materials = scene.items(scene.scene.materials)
        material_index = {m.element_id: k for k, m in enumerate(materials)}
        count = 0
        for mesh in scene.items(scene.scene.meshes):
            skins = scene.items(mesh.skin_deformers)
            if not skins:
                continue
            if len(skins) > 1:
                raise scene.error(f"mesh {mesh.name!r} has {len(skins)} skin deformers; need one")
            v = np.array(mesh.vertices, dtype=np.float64).reshape(-1, 3)  # (V, 3) geometry
            if not np.isfinite(v).all():
                raise scene.error(f"mesh {mesh.name!r}: non-finite vertex positions")
            world = np.zeros_like(v)
            w_full = np.zeros((len(v), len(rig.nodes)))
            for cluster in scene.items(skins[0].clusters):
                idx = np.array(cluster.vertices, dtype=np.int64)
                w = np.array(cluster.weights, dtype=np.float64)
                if len(idx) != len(w) or ((idx < 0) | (idx >= len(v))).any():
                    raise scene.error(
                        f"cluster {cluster.name!r}: {len(idx)} vertex indices for {len(w)}"
                        f" weights, or an index outside the mesh's {len(v)} vertices"
                    )
                if not np.isfinite(w).all():
                    raise scene.error(f"cluster {cluster.name!r}: non-finite weights")
                bone = ids[cluster.bone_node.element_id]
                if bone not in rig_index:
                    raise scene.error(f"cluster {cluster.name!r} binds a node outside the rig")
                with np.errstate(all="ignore"):  # a broken bind matrix: refused below
                    m = _matrix(cluster.bind_to_world) @ _matrix(cluster.geometry_to_bone)
                    np.add.at(world, idx, w[:, None] * (v[idx] @ m[:3, :3].T + m[:3, 3]))
                np.add.at(w_full[:, rig_index[bone]], idx, w)
            sums = w_full.sum(axis=1, keepdims=True)
            if (sums <= 0).any():
                raise scene.error(
                    f"mesh {mesh.name!r}: {int((sums <= 0).sum())} unweighted vertices"
                )
            with np.errstate(all="ignore"):
                bound = world / sums
            if not (np.abs(bound) <= MAX_ABS_CM).all():  # NaN compares False: refused too
                raise scene.error(
                    f"mesh {mesh.name!r}: its skin's bind matrices put vertices beyond"
                    f" ±{MAX_ABS_CM:g} cm or at non-finite positions"
                )
            vertices.append(bound)
            weights.append(w_full / sums)
            triangles, polygon = _triangles(scene, mesh)
            faces.append(triangles + count)
            own = [material_index[m.element_id] for m in scene.items(mesh.materials)]
            polygon_material = np.array(mesh.face_material, dtype=np.int64).reshape(-1)
            if own and len(polygon_material) == len(mesh.faces):
                face_materials.append(
                    np.array(own)[polygon_material[polygon].clip(0, len(own) - 1)]
                )
            else:
                face_materials.append(np.full(len(triangles), -1, dtype=np.int64))
            count += len(v)
        if not vertices:
            raise scene.error("no skinned mesh")
        unit_m = float(scene.scene.settings.original_unit_meters)
        return (
            rig.names, rig.parents, rig.bind_world, np.concatenate(vertices),
            np.concatenate(faces), np.concatenate(weights), unit_m,
            [_material(m) for m in materials], np.concatenate(face_materials),
        )  # fmt: skip


def _triangles(scene: _Scene, mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3) triangles over the mesh's vertices, polygons fanned from their first corner,
    and (F,) the polygon each triangle comes from."""
    corners = np.array(mesh.vertex_indices, dtype=np.int64)
    polygons = np.array([(f.index_begin, f.num_indices) for f in mesh.faces], dtype=np.int64)
    polygons = polygons.reshape(-1, 2)
    out, source = [], []
    for k in range(3, int(polygons[:, 1].max(initial=3)) + 1):
        which = np.flatnonzero(polygons[:, 1] == k)
        begin = polygons[which, 0]
        for i in range(1, k - 1):  # fan (0, i, i + 1): exact for the convex quads Mixamo writes
            out.append(corners[np.stack((begin, begin + i, begin + i + 1), axis=1)])
            source.append(which)
    if not out:
        raise scene.error(f"mesh {mesh.name!r} has no polygons")
    return np.concatenate(out), np.concatenate(source)


def _stacks(scene: _Scene) -> list[Any]:
    return scene.items(scene.scene.anim_stacks)


def clip_names(stream: BinaryIO, source: str | os.PathLike = "<stream>") -> list[str]:
    """The file's animation stacks (takes), in file order."""
    return _isolated(_parse_clip_names, stream.read(), Path(source))


def _parse_clip_names(data: bytes, source: Path) -> list[str]:
    with _Scene(data, source) as scene:
        return [str(stack.name) for stack in _stacks(scene)]


def default_clip(stream: BinaryIO, source: str | os.PathLike = "<stream>") -> int:
    """The index of the take ``read_motion`` reads without ``clip``: the longest one.

    Raises:
        StarInputError: for an unreadable file or one with no animation stack.
    """
    return _isolated(_parse_default_clip, stream.read(), Path(source))


def _parse_default_clip(data: bytes, source: Path) -> int:
    with _Scene(data, source) as scene:
        stacks = _stacks(scene)
        if not stacks:
            raise scene.error("no animation stack")
        return _default_stack(scene, stacks, float(scene.scene.settings.frames_per_second))


def read_motion(
    stream: BinaryIO, source: str | os.PathLike = "<stream>", *, clip: int | str | None = None
) -> Motion:
    """One animation stack on the file's full rig (fold it with ``rig.to_canonical``).

    Args:
        stream: the .fbx bytes.
        source: the file's path, for messages.
        clip: the stack's index or name (see ``clip_names``); None: the longest take
            (``_default_stack``).
    Returns:
        The clip sampled at the file's frame rate (``FrameRate``/``TimeMode``) on every frame
        from the stack's start to its end, inclusive; local rotations relative to the bind
        pose, root world positions in cm; named after the file stem.
    Raises:
        StarDependencyError: if ufbx is not installed.
        StarInputError: for an unreadable file or an unknown clip.
    """
    source = Path(source)
    names, parents, bind_world, world, fps = _isolated(_parse_motion, stream.read(), source, clip)
    check_finite_cm(source, "bind pose", bind_world)
    check_finite_cm(source, "animation", world)
    skeleton, bind_rotations = bind.bind_skeleton(names, parents, bind_world, 1.0)
    return bind.rig_motion(skeleton, bind_rotations, world, 1.0, fps, source.name.split(".")[0])


def _frame_span(stack: Any, fps: float) -> tuple[int, int]:
    """The first and last frame of an animation stack at the file's rate."""
    return round(stack.time_begin * fps), round(stack.time_end * fps)


def _default_stack(scene: _Scene, stacks: list[Any], fps: float) -> int:
    """The take used without --clip: the longest, then one with animation curves, then the
    first. Exporters add short or empty takes beside the real one (x_bot.fbx: a 2-frame
    "mixamo.com" beside the 101-frame "Take 001"; samba_dancing.fbx: an empty 30-frame
    "Take 001" beside the 547-frame dance)."""

    def key(k: int) -> tuple[int, int, int]:
        first, last = _frame_span(stacks[k], fps)
        layers = scene.items(stacks[k].anim.layers)
        curves = sum(len(layer.anim_values) for layer in layers)
        return last - first + 1, int(curves > 0), -k

    return max(range(len(stacks)), key=key)


def _parse_motion(data: bytes, source: Path, clip: int | str | None) -> tuple[Any, ...]:
    """In the child: the rig and the stack's world transforms of every frame, as arrays."""
    with _Scene(data, source) as scene:
        stacks = _stacks(scene)
        names = [s.name for s in stacks]
        if not stacks:
            raise scene.error("no animation stack")
        fps = float(scene.scene.settings.frames_per_second)
        if clip is None:
            clip = _default_stack(scene, stacks, fps)
        stack = stacks[bind.clip_index(clip, names, "animation stack", scene.error)]
        first, last = _frame_span(stack, fps)
        rig = _Rig(scene)
        anim = stack.anim
        nodes = [scene.nodes[n] for n in rig.nodes]
        evaluate = scene.ufbx.evaluate_transform
        num_frames = last - first + 1
        trs = np.empty((num_frames, len(nodes), 10))  # translation, rotation xyzw, scale
        for t in range(num_frames):
            for j, node in enumerate(nodes):
                local = evaluate(anim, node, (first + t) / fps)  # FBX's node_to_parent
                trs[t, j] = (*local.translation, *local.rotation, *local.scale)
        # ufbx.transform_to_matrix crashes in 0.0.5; the same T · R · S product, batched.
        local = bind.trs_matrices(trs[..., :3], trs[..., 3:7], trs[..., 7:])  # (T, J, 4, 4)
        world = np.empty_like(local)
        world[:, 0] = rig.above_root @ local[:, 0]
        for j in range(1, len(nodes)):
            world[:, j] = world[:, rig.parents[j]] @ local[:, j]
        return list(rig.names), list(rig.parents), rig.bind_world, world, fps


def _isolated(parse: Callable[..., Any], data: bytes, source: Path, *args: Any) -> Any:
    """``_fbx_child.isolated``, once ufbx is known to be installed (said before any fork)."""
    _ufbx()
    return isolated(parse, data, source, *args)
