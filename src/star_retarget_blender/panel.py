"""The STaR tab of the 3D view's sidebar, and the scene settings it edits."""

import bpy

from .operator import RetargetOptions, STAR_RETARGET_OT_retarget
from .scene_read import armature_meshes

__all__ = ["STAR_RETARGET_PT_retarget", "StarRetargetSettings"]


# The settings the panel hands to the operator, by the same names.
_OPERATOR_SETTINGS = (
    "method", "root", "feet_lock", "strength", "use_frame_range", "frame_start", "frame_end",
    "joint_map",
)  # fmt: skip


def _is_armature(_settings: bpy.types.PropertyGroup, obj: bpy.types.Object) -> bool:
    return obj.type == "ARMATURE"


class StarRetargetSettings(RetargetOptions, bpy.types.PropertyGroup):
    """The panel's choices, kept with the scene (``scene.star_retarget``)."""

    source: bpy.props.PointerProperty(
        name="Source", type=bpy.types.Object, poll=_is_armature, description="plays the action"
    )
    target: bpy.props.PointerProperty(
        name="Target", type=bpy.types.Object, poll=_is_armature, description="gets the action"
    )


class STAR_RETARGET_PT_retarget(bpy.types.Panel):  # noqa: N801 (Blender's CATEGORY_PT_name)
    bl_label = "STaR Retarget"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "STaR"

    def draw(self, context: bpy.types.Context) -> None:
        settings = context.scene.star_retarget
        layout = self.layout
        layout.use_property_split = True
        layout.prop(settings, "source")
        source = settings.source
        if source is not None:
            if source.animation_data is None:
                layout.label(text="No action on the source", icon="ERROR")
            else:
                layout.prop(source.animation_data, "action")
        layout.prop(settings, "target")
        if settings.target is not None:
            meshes = armature_meshes(settings.target)
            column = layout.column(align=True)
            if not meshes:
                column.label(text="No mesh bound to the target", icon="ERROR")
            for mesh in meshes:
                column.label(text=mesh.name, icon="MESH_DATA")
        layout.prop(settings, "method")
        if settings.method == "star":
            layout.prop(settings, "strength", slider=True)
        layout.prop(settings, "root")
        layout.prop(settings, "feet_lock")
        layout.prop(settings, "use_frame_range")
        if settings.use_frame_range:
            column = layout.column(align=True)
            column.prop(settings, "frame_start")
            column.prop(settings, "frame_end")
        layout.prop(settings, "joint_map")
        row = layout.row()
        row.scale_y = 1.5
        row.enabled = source is not None and settings.target is not None
        op = row.operator(
            STAR_RETARGET_OT_retarget.bl_idname, text="Retarget", icon="ARMATURE_DATA"
        )
        op.source = source.name if source is not None else ""
        op.target = settings.target.name if settings.target is not None else ""
        for name in _OPERATOR_SETTINGS:
            setattr(op, name, getattr(settings, name))
