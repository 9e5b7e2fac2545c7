"""Headless Blender (the bpy module) side of the add-on's tests: build a scene, run the operator.

Run as ``python blender_scene.py SPEC.json`` in its own process (bpy is one global Blender
per process, and this keeps torch out of it, as in Blender). It only acts and records; the
test asserts. SPEC holds:

- ``zip``, ``install`` ("classic": addon_install + addon_enable; "extension":
  extensions.package_install_files);
- ``target_fbx``: the character; ``source``: {"fbx": PATH} or {"bvh": PATH, "scale": S};
- ``runs``: a list of operator keyword arguments (source and target are filled in);
- ``errors``: true to run the failure cases instead;
- ``out``: the .npz to write (and ``out`` + ".json" beside it).
"""

import json
import os
import sys
import traceback
from unittest import mock

import bpy
import numpy as np

_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # Blender -> Y up


def _install(zip_path: str, how: str) -> str:
    if how == "classic":
        bpy.ops.preferences.addon_install(filepath=zip_path)
        bpy.ops.preferences.addon_enable(module="star_retarget_blender")
        return "star_retarget_blender"
    bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True
    )
    return "bl_ext.user_default.star_retarget_blender"


def _new_armature(before: set) -> bpy.types.Object:
    return next(o for o in bpy.data.objects if o not in before and o.type == "ARMATURE")


def _import(spec: dict) -> bpy.types.Object:
    before = set(bpy.data.objects)
    if "fbx" in spec:
        bpy.ops.import_scene.fbx(filepath=spec["fbx"])
    else:
        bpy.ops.import_anim.bvh(
            filepath=spec["bvh"], global_scale=spec["scale"], update_scene_fps=True
        )
    return _new_armature(before)


def _keys(action: bpy.types.Action) -> np.ndarray:
    """Every key of every curve of an action, (K, 2), in a fixed order."""
    curves = sorted(action.fcurves, key=lambda c: (c.data_path, c.array_index))
    return np.concatenate([np.array([k.co[:] for k in c.keyframe_points]) for c in curves])


def _state(obj: bpy.types.Object) -> np.ndarray:
    """An armature's action keys, bone rest matrices and object matrix, flattened."""
    rest = np.array([np.array(b.matrix_local) for b in obj.data.bones])
    return np.concatenate(
        [_keys(obj.animation_data.action).ravel(), rest.ravel(), np.ravel(obj.matrix_world)]
    )


def _world_heads_cm(obj: bpy.types.Object, frames: range) -> np.ndarray:
    """(T, J, 3) world positions of the bones' heads in each frame, cm, Y up."""
    scene, out = bpy.context.scene, []
    for frame in frames:
        scene.frame_set(frame)
        world = obj.matrix_world
        out.append([tuple(world @ pose_bone.head) for pose_bone in obj.pose.bones])
    return np.array(out) @ _Y_UP.T * 100.0


def _error(**kwargs) -> str:
    """The operator's error message (a CANCELLED operator with an ERROR report raises)."""
    try:
        bpy.ops.star_retarget.retarget(**kwargs)
    except RuntimeError as err:
        return str(err).strip()
    return "no error"


def _failures(module: str, target: bpy.types.Object, source: bpy.types.Object) -> dict:
    """The messages of the failure cases, and whether any of them touched the target."""
    actions, target_action = set(bpy.data.actions), target.animation_data.action
    common = {"target": target.name, "method": "copy"}
    messages = {}
    star = os.environ.pop("STAR_RETARGET_STAR")
    path = os.environ["PATH"]
    os.environ["PATH"] = "/nonexistent"
    messages["no_star"] = _error(source=source.name, **common)
    os.environ["PATH"] = path
    os.environ["STAR_RETARGET_STAR"] = "/nonexistent/star"
    messages["bad_star_path"] = _error(source=source.name, **common)
    os.environ["STAR_RETARGET_STAR"] = star
    # A rig of three bones nobody could map onto a humanoid.
    armature = bpy.data.armatures.new("Stick")
    stick = bpy.data.objects.new("Stick", armature)
    bpy.context.scene.collection.objects.link(stick)
    bpy.context.view_layer.objects.active = stick
    bpy.ops.object.mode_set(mode="EDIT")
    parent = None
    for k, name in enumerate(("a", "b", "c")):
        bone = armature.edit_bones.new(name)
        bone.head, bone.tail, bone.parent = (0, 0, k), (0, 0, k + 1), parent
        parent = bone
    bpy.ops.object.mode_set(mode="OBJECT")
    messages["no_action"] = _error(source="Stick", **common)
    for frame in (1, 10):
        stick.pose.bones["b"].rotation_quaternion = (1, 0, 0, 0) if frame == 1 else (0.9, 0.4, 0, 0)
        stick.pose.bones["b"].keyframe_insert("rotation_quaternion", frame=frame)
    messages["unmappable_rig"] = _error(source="Stick", **common)
    bpy.ops.object.mode_set(mode="EDIT")
    messages["edit_mode"] = _error(source="Stick", **common)
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.context.scene.collection.objects.unlink(stick)
    messages["not_in_view_layer"] = _error(source="Stick", **common)
    prefs = bpy.context.preferences.addons[module].preferences
    prefs.max_frames = 10
    messages["long_clip"] = _error(source=source.name, **common)
    return {
        "messages": messages,
        "target_untouched": target.animation_data.action == target_action
        and set(bpy.data.actions) - actions == {stick.animation_data.action},
    }


def _panel(source: bpy.types.Object, target: bpy.types.Object) -> dict:
    """What the sidebar panel draws for this source and target (a recording layout: a
    headless Blender has no window to draw in)."""
    settings = bpy.context.scene.star_retarget
    settings.source, settings.target, settings.method = source, target, "copy"
    panel = bpy.types.STAR_RETARGET_PT_retarget
    layout = mock.MagicMock()
    panel.draw(mock.Mock(layout=layout), bpy.context)
    operator = layout.row.return_value.operator
    return {
        "where": [panel.bl_space_type, panel.bl_region_type, panel.bl_category],
        "props": [call.args[1] for call in layout.prop.call_args_list],
        "labels": [c.kwargs["text"] for c in layout.column.return_value.label.call_args_list],
        "button": [operator.call_args.args[0], operator.call_args.kwargs["text"]],
        "operator": {
            name: getattr(operator.return_value, name) for name in ("source", "target", "method")
        },
    }


def main(spec_path: str) -> None:
    with open(spec_path, encoding="utf-8") as stream:
        spec = json.load(stream)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    module = _install(spec["zip"], spec["install"])
    try:
        _scene(spec, module)
    finally:
        bpy.ops.preferences.addon_disable(module=module)  # runs the add-on's unregister()


def _scene(spec: dict, module: str) -> None:
    target = _import({"fbx": spec["target_fbx"]})  # first: the source's import sets the fps
    source = _import(spec["source"])
    record: dict = {"module": module, "fps": bpy.context.scene.render.fps}
    if spec.get("errors"):
        record.update(_failures(module, target, source))
        with open(spec["out"] + ".json", "w", encoding="utf-8") as stream:
            json.dump(record, stream)
        return
    operator = bpy.types.STAR_RETARGET_OT_retarget
    record["bl_options"] = sorted(operator.bl_options)
    record["panel"] = _panel(source, target)
    arrays = {"source_before": _state(source)}
    # By name after each run: an undo push (the operator is REGISTER, UNDO) can leave Python's
    # references to data blocks dangling (a stale Action crashed bpy 4.2 here).
    source_name, target_name, names = source.name, target.name, []
    for k, run in enumerate(spec["runs"]):
        result = bpy.ops.star_retarget.retarget(source=source_name, target=target_name, **run)
        target = bpy.data.objects[target_name]
        action = target.animation_data.action
        names.append(action.name)
        record[f"result_{k}"] = sorted(result)
        if k == 0:
            start, end = action.frame_range
            frames = range(round(start), round(end) + 1)
            arrays["heads_cm"] = _world_heads_cm(target, frames)
            arrays["first_keys"] = _keys(action)
            record["frames"] = [frames.start, frames.stop]
    source = bpy.data.objects[source_name]
    arrays["first_keys_after"] = _keys(bpy.data.actions[names[0]])
    arrays["source_after"] = _state(source)
    record.update(
        action_names=names,
        source_action=source.animation_data.action.name,
        bone_names=[pose_bone.name for pose_bone in target.pose.bones],
    )
    np.savez(spec["out"], **arrays)
    with open(spec["out"] + ".json", "w", encoding="utf-8") as stream:
        json.dump(record, stream)


if __name__ == "__main__":
    # os._exit, not a normal exit: the bpy 4.2 module segfaults in its teardown once any
    # property with a Python callback was registered (a PointerProperty poll, an update, an
    # enum items function; enabling Blender's own rigify does it too), whatever the script did.
    try:
        main(sys.argv[1])
    except BaseException:
        traceback.print_exc()
        sys.stderr.flush()
        os._exit(1)
    sys.stdout.flush()
    os._exit(0)
