"""The add-on's preferences: where ``star`` is, and how long a clip and a run may be."""

import bpy

from .errors import RetargetError
from .star_process import ENV_VAR, find_star

__all__ = ["StarRetargetPreferences", "preferences"]


class StarRetargetPreferences(bpy.types.AddonPreferences):
    # The add-on's own package: "star_retarget_blender" installed the classic way,
    # "bl_ext.REPOSITORY.star_retarget_blender" as an extension.
    bl_idname = __package__

    star_path: bpy.props.StringProperty(
        name="star executable",
        description=f"star-retarget's star command; empty: ${ENV_VAR}, else the one on PATH",
        subtype="FILE_PATH",
        default="",
    )
    max_frames: bpy.props.IntProperty(
        name="Frame limit",
        description="refuse a clip longer than this many frames (pick a frame range instead)",
        default=20000,
        min=1,
    )
    timeout_s: bpy.props.IntProperty(
        name="Time limit (s)",
        description="stop star retarget after this many seconds",
        default=900,
        min=1,
    )

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        layout.prop(self, "star_path")
        try:
            layout.label(text=f"Runs: {find_star(self.star_path)}", icon="CHECKMARK")
        except RetargetError as err:
            layout.label(text=str(err), icon="ERROR")
        row = layout.row()
        row.prop(self, "max_frames")
        row.prop(self, "timeout_s")


def preferences(context: bpy.types.Context) -> StarRetargetPreferences:
    """This add-on's preferences."""
    return context.preferences.addons[__package__].preferences
