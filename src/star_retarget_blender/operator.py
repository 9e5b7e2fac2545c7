"""``bpy.ops.star_retarget.retarget``: the source armature's action onto the target armature.

The source's action, as the scene plays it over the frame range, goes to a BVH file (cm,
Y up, its rest pose as identity); the target, with its meshes, to a GLB file. ``star
retarget`` writes its result onto the target's own full rig (``-o result.glb`` with a GLB
target: every joint, fingers from a source that has them). The result's joint transforms
become a new action on the target, keyed on the same frames and named after the source's
action. The source, the target's rest pose and its other actions are left as they are;
undo removes the new action.
"""

import contextlib
import functools
import os
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import bpy
import numpy as np

from .action_write import write_action
from .bvh_write import write_bvh
from .errors import RetargetError
from .glb_anim import read_glb_nodes
from .pose_math import bone_basis, bvh_rig, check_inheritance, target_pose
from .preferences import preferences
from .scene_read import BoneTree, armature_meshes, export_glb, rest_matrices, sample_world_pose
from .star_process import METHODS, ROOT_POLICIES, find_star, retarget_command, run_star

__all__ = ["RetargetOptions", "STAR_RETARGET_OT_retarget"]

SOURCE_FILE, TARGET_FILE, RESULT_FILE = "source.bvh", "target.glb", "result.glb"


def _armature(name: str, role: str) -> bpy.types.Object:
    obj = bpy.data.objects.get(name)
    if obj is None or obj.type != "ARMATURE":
        found = "no object" if obj is None else f"a {obj.type.lower()}, not an armature"
        raise RetargetError(f"{role} '{name}': {found}")
    return obj


class RetargetOptions:
    """The settings of a retarget that the operator takes and the panel keeps, by one name
    each (a mixin: Blender registers a class's annotations and its bases')."""

    method: bpy.props.EnumProperty(name="Method", items=METHODS, default="star")
    root: bpy.props.EnumProperty(name="Root motion", items=ROOT_POLICIES, default="legs")
    feet_lock: bpy.props.BoolProperty(
        name="Foot lock", description="plant the feet where the source plants them"
    )
    strength: bpy.props.FloatProperty(
        name="Strength",
        description=(
            "how much of the network's limb correction (method STaR): 0 is Copy, 1 the "
            "network; less stays closer to the source, more keeps the limbs further out"
        ),
        default=1.0,
        min=0.0,
        max=2.0,
    )
    use_frame_range: bpy.props.BoolProperty(
        name="Frame range", description="only these frames; off: the action's own frame range"
    )
    frame_start: bpy.props.IntProperty(name="Start", default=1)
    frame_end: bpy.props.IntProperty(name="End", default=250)
    joint_map: bpy.props.StringProperty(
        name="Joint map",
        description=(
            'a JSON file naming the source rig\'s joints ({"joints": {"Hips": "pelvis", '
            "...}}) when star-retarget cannot map it; empty: its own conventions"
        ),
        subtype="FILE_PATH",
    )


class STAR_RETARGET_OT_retarget(RetargetOptions, bpy.types.Operator):  # noqa: N801 (Blender's CATEGORY_OT_name)
    """Retarget the source armature's action onto the target armature with star-retarget"""

    bl_idname = "star_retarget.retarget"
    bl_label = "Retarget"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 (a set is what Blender reads)

    source: bpy.props.StringProperty(name="Source", description="the source armature object")
    target: bpy.props.StringProperty(name="Target", description="the target armature object")
    keep_files: bpy.props.StringProperty(
        name="Keep files in",
        description=(
            f"a folder to keep {SOURCE_FILE}, {TARGET_FILE} and {RESULT_FILE} in; "
            "empty: a temporary folder, removed afterwards"
        ),
        subtype="DIR_PATH",
    )

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        # Edit mode holds bone changes that the armature data does not have yet.
        if context.mode in {"OBJECT", "POSE"}:
            return True
        cls.poll_message_set("STaR Retarget works in Object or Pose mode")
        return False

    def execute(self, context: bpy.types.Context) -> set[str]:
        window_manager = context.window_manager
        window_manager.progress_begin(0, 100)
        try:
            message = self._retarget(context, lambda f: window_manager.progress_update(100 * f))
        except RetargetError as err:
            self.report({"ERROR"}, f"STaR Retarget: {err}")
            return {"CANCELLED"}
        finally:
            window_manager.progress_end()
        self.report({"INFO"}, message)
        return {"FINISHED"}

    def _frames(self, action: bpy.types.Action, limit: int) -> range:
        if self.use_frame_range:
            frames = range(self.frame_start, self.frame_end + 1)
        else:
            start, end = action.frame_range
            frames = range(round(start), round(end) + 1)
        if len(frames) < 1:
            raise RetargetError(f"frame range {frames.start}-{frames.stop - 1} is empty")
        if len(frames) > limit:
            raise RetargetError(
                f"the clip is {len(frames)} frames long ({frames.start}-{frames.stop - 1}), "
                f"beyond the limit of {limit}: choose a shorter frame range, or raise the "
                "frame limit in Preferences > Add-ons > STaR Retarget"
            )
        return frames

    def _prepare(self, context: bpy.types.Context) -> "_Job":
        """Everything checked before any file is written."""
        source = _armature(self.source, "source")
        target = _armature(self.target, "target")
        if source == target:
            raise RetargetError(f"source and target are the same armature '{source.name}'")
        action = source.animation_data.action if source.animation_data else None
        if action is None:
            raise RetargetError(f"source '{source.name}' has no action to retarget")
        prefs = preferences(context)
        frames = self._frames(action, prefs.max_frames)
        star = find_star(prefs.star_path)
        meshes = armature_meshes(target)
        if not meshes:
            raise RetargetError(
                f"target '{target.name}' has no mesh bound to it (an Armature modifier): "
                "star-retarget needs the character's mesh"
            )
        for obj in (source, target, *meshes):
            if obj.name not in context.view_layer.objects:
                raise RetargetError(
                    f"'{obj.name}' is not in the view layer (an excluded collection?): "
                    "Blender neither plays nor exports it"
                )
        target_tree = BoneTree(target)
        for name in target_tree.names:
            bone = target.data.bones[name]
            check_inheritance(
                name, bone.use_inherit_rotation, bone.inherit_scale, bone.use_local_location
            )
        command = functools.partial(
            retarget_command,
            star,
            method=self.method,
            root=self.root,
            feet_lock=self.feet_lock,
            strength=self.strength,
            joint_map=bpy.path.abspath(self.joint_map) if self.joint_map else "",
        )
        return _Job(source, BoneTree(source), action, frames, target, target_tree, meshes,
                    command, prefs.timeout_s)  # fmt: skip

    def _retarget(self, context: bpy.types.Context, progress: Callable[[float], None]) -> str:
        job = self._prepare(context)
        with _exchange_folder(self.keep_files) as folder:
            return _run(context, job, folder, progress)


@dataclass(frozen=True)
class _Job:
    """What one retarget reads and runs, checked."""

    source: bpy.types.Object
    source_tree: BoneTree
    action: bpy.types.Action
    frames: range
    target: bpy.types.Object
    target_tree: BoneTree
    meshes: list
    command: Callable[[str, str, str], list[str]]  # (source, target, output) -> argv
    timeout_s: float


@contextlib.contextmanager
def _exchange_folder(keep: str) -> Iterator[str]:
    """The folder the files go to: ``keep`` (made if missing), else a temporary one."""
    if not keep:
        with tempfile.TemporaryDirectory(prefix="star_retarget_") as folder:
            yield folder
        return
    folder = bpy.path.abspath(keep)
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as err:
        raise RetargetError(f"{folder}: cannot make the folder: {err.strerror or err}") from err
    yield folder


def _run(
    context: bpy.types.Context, job: _Job, folder: str, progress: Callable[[float], None]
) -> str:
    """Export, run star, read the result back as a new action; star's summary line."""
    paths = [os.path.join(folder, name) for name in (SOURCE_FILE, TARGET_FILE, RESULT_FILE)]
    source_path, target_path, result_path = paths
    rest, posed = sample_world_pose(
        context, job.source, job.source_tree, job.frames, lambda f: progress(0.3 * f)
    )
    fps = context.scene.render.fps / context.scene.render.fps_base
    tree = job.source_tree
    write_bvh(bvh_rig(tree.names, tree.parents, rest, posed, fps), source_path)
    export_glb(context, job.target, job.meshes, target_path)
    progress(0.4)
    try:
        run = run_star(job.command(source_path, target_path, result_path), job.timeout_s)
    except RetargetError as err:  # star names its inputs by path: say which armature it was
        message = str(err).replace(source_path, f"source '{job.source.name}'")
        message = message.replace(target_path, f"target '{job.target.name}'")
        message = message.replace("--joint-map FILE.json", "a Joint map file")  # this panel's
        raise RetargetError(message) from err
    progress(0.9)
    exported, result = read_glb_nodes(target_path), read_glb_nodes(result_path)
    # star drops the synthetic T-pose frame 0 of a CMU conversion (its rig map's rest frame).
    dropped = len(job.frames) - len(result.frames_world)
    if dropped not in (0, 1):
        raise RetargetError(
            f"{result_path}: {len(result.frames_world)} frames for a clip of {len(job.frames)}"
        )
    names = job.target_tree.names
    try:
        nodes = [exported.index(name) for name in names]
        result_nodes = [result.index(name) for name in names]
    except ValueError as err:
        raise RetargetError(
            f"a bone of '{job.target.name}' is missing from a GLB file: {err}"
        ) from err
    bone_rest = rest_matrices(job.target, job.target_tree)
    pose = target_pose(
        exported.rest_world[nodes],
        result.frames_world[:, result_nodes],
        np.array(job.target.matrix_world, dtype=np.float64),
        bone_rest,
    )
    basis = bone_basis(pose, bone_rest, job.target_tree.parents)
    new = write_action(job.target, job.action.name, names, job.frames.start + dropped, basis)
    progress(1.0)
    return f"'{new.name}' on '{job.target.name}': {run.summary}"
