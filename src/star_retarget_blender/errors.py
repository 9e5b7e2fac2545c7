"""The add-on's one error: something the user can act on, shown as one line in Blender."""

__all__ = ["RetargetError"]


class RetargetError(Exception):
    """A retarget that cannot be done, and why; the operator reports it and cancels."""
