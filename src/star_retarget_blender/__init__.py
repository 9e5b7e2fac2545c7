"""STaR Retarget for Blender 4.2 and later: an armature's action onto another character.

A Blender add-on, installable as an extension (``blender_manifest.toml``) or the classic way
(``bl_info``). It does not import star_retarget (Blender's Python has no torch): it runs the
installed ``star retarget`` command on files it exports, and reads the result back. The
bpy modules are imported in ``register``, so the plain ones (``bvh_write``, ``glb_anim``,
``pose_math``, ``star_process``) import and test without Blender.
"""

bl_info = {
    "name": "STaR Retarget",
    "author": "star-retarget developers",
    "version": (0, 1, 0),
    "blender": (4, 2, 0),
    "location": "3D Viewport > Sidebar > STaR",
    "description": "Retarget an armature's action onto another character with star-retarget",
    "category": "Animation",
}


def _classes() -> tuple:
    from .operator import STAR_RETARGET_OT_retarget
    from .panel import STAR_RETARGET_PT_retarget, StarRetargetSettings
    from .preferences import StarRetargetPreferences

    return (
        StarRetargetPreferences,
        StarRetargetSettings,
        STAR_RETARGET_OT_retarget,
        STAR_RETARGET_PT_retarget,
    )


def register() -> None:
    import bpy

    from .panel import StarRetargetSettings

    for cls in _classes():
        bpy.utils.register_class(cls)
    bpy.types.Scene.star_retarget = bpy.props.PointerProperty(type=StarRetargetSettings)


def unregister() -> None:
    import bpy

    del bpy.types.Scene.star_retarget
    for cls in reversed(_classes()):
        bpy.utils.unregister_class(cls)
