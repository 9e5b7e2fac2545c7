"""The user-facing retargeting API."""

from .methods import METHODS, RetargetMethod, RetargetRequest, get_method, register_method

__all__ = ["METHODS", "RetargetMethod", "RetargetRequest", "get_method", "register_method"]
