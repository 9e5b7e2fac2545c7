"""What the operator reads from the scene: an armature's bone tree, its meshes, the source's pose
in every frame, and the target as a GLB file.

Reading changes nothing that is saved: frames are stepped with ``scene.frame_set`` and the
current frame is restored; the export selects the target and its meshes, and the selection
and the active object are restored after it.
"""

import bpy
import numpy as np

from .errors import RetargetError

__all__ = ["BoneTree", "armature_meshes", "export_glb", "rest_matrices", "sample_world_pose"]


class BoneTree:
    """An armature's bones, depth first from its one root bone.

    Raises:
        RetargetError: if the armature has several root bones, or none.

    Attributes:
        names: J bone names.
        parents: J parent indices into ``names``, -1 for the root.
        data_index: J indices of these bones in ``armature.bones`` (and ``pose.bones``).
    """

    def __init__(self, obj: bpy.types.Object) -> None:
        bones = obj.data.bones
        roots = [bone for bone in bones if bone.parent is None]
        if len(roots) != 1:
            listed = ", ".join(bone.name for bone in roots[:4])
            raise RetargetError(
                f"armature '{obj.name}' has {len(roots)} root bones ({listed}); "
                "star-retarget needs one skeleton tree (parent them under one bone)"
            )
        self.names: list[str] = []
        self.parents: list[int] = []
        stack = [(roots[0], -1)]
        while stack:
            bone, parent = stack.pop()
            self.parents.append(parent)
            self.names.append(bone.name)
            here = len(self.names) - 1
            stack.extend((child, here) for child in reversed(bone.children))
        order = {bone.name: k for k, bone in enumerate(bones)}
        self.data_index = np.array([order[name] for name in self.names])


def _matrices(collection, prop: str) -> np.ndarray:
    """(N, 4, 4) float64 row-major matrices of ``prop`` of every item (foreach_get is
    column-major)."""
    buffer = np.empty(len(collection) * 16, dtype=np.float32)
    collection.foreach_get(prop, buffer)
    return buffer.reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)


def rest_matrices(obj: bpy.types.Object, tree: BoneTree) -> np.ndarray:
    """(J, 4, 4) the bones' rest matrices in armature space (``bone.matrix_local``)."""
    return _matrices(obj.data.bones, "matrix_local")[tree.data_index]


def armature_meshes(obj: bpy.types.Object) -> list[bpy.types.Object]:
    """The mesh objects an Armature modifier binds to ``obj``, in name order."""
    return sorted(
        (
            mesh
            for mesh in bpy.data.objects
            if mesh.type == "MESH"
            and any(m.type == "ARMATURE" and m.object == obj for m in mesh.modifiers)
        ),
        key=lambda mesh: mesh.name,
    )


def sample_world_pose(
    context: bpy.types.Context,
    obj: bpy.types.Object,
    tree: BoneTree,
    frames: range,
    progress=None,
) -> tuple[np.ndarray, np.ndarray]:
    """The bones' world matrices at rest and in each frame, as the scene evaluates them
    (action, NLA, constraints and drivers included).

    Args:
        context: for the scene.
        obj: the armature object.
        tree: its bones.
        frames: the scene frames to sample.
        progress: called with the fraction done, or None.
    Returns:
        (J, 4, 4) rest (``matrix_world @ bone.matrix_local`` at the first frame) and
        (T, J, 4, 4) posed (``matrix_world @ pose_bone.matrix``) world matrices, metres.
    """
    scene = context.scene
    current, subframe = scene.frame_current, scene.frame_subframe
    posed = np.empty((len(frames), len(tree.names), 4, 4))
    try:
        for k, frame in enumerate(frames):
            scene.frame_set(frame)
            world = np.array(obj.matrix_world, dtype=np.float64)
            posed[k] = world @ _matrices(obj.pose.bones, "matrix")[tree.data_index]
            if k == 0:
                rest = world @ rest_matrices(obj, tree)
            if progress is not None:
                progress((k + 1) / len(frames))
    finally:
        scene.frame_set(current, subframe=subframe)
    return rest, posed


def export_glb(context: bpy.types.Context, obj: bpy.types.Object, meshes: list, path: str) -> None:
    """Write the armature and its meshes, at rest and without animation, as a GLB file.

    Raises:
        RetargetError: if Blender's glTF exporter fails.
    """
    view_layer = context.view_layer
    selected = [o for o in view_layer.objects if o.select_get()]
    active = view_layer.objects.active
    try:
        for other in selected:
            other.select_set(False)
        for chosen in (obj, *meshes):
            chosen.select_set(True)
        view_layer.objects.active = obj
        bpy.ops.export_scene.gltf(
            filepath=path,
            export_format="GLB",
            use_selection=True,
            export_animations=False,
            export_materials="NONE",  # star-retarget reads the mesh and skin only
            export_yup=True,
            export_skins=True,
        )
    except RuntimeError as err:
        raise RetargetError(f"the glTF export of '{obj.name}' failed: {err}") from err
    finally:
        for chosen in (obj, *meshes):
            chosen.select_set(False)
        for other in selected:
            other.select_set(True)
        view_layer.objects.active = active
