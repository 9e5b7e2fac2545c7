"""Finding the installed ``star`` command and running ``star retarget`` in a subprocess.

No bpy, and no import of star_retarget: Blender's Python has no torch, so the add-on talks to
star-retarget only through its command line. ``star`` prints a failure as one line on stderr
(``star: error: ...``); that line is what the user sees in Blender.
"""

import os
import shutil
import subprocess
from dataclasses import dataclass

from .errors import RetargetError

__all__ = [
    "ENV_VAR",
    "FEET_MODES",
    "METHODS",
    "ROOT_POLICIES",
    "StarRun",
    "find_star",
    "retarget_command",
    "run_star",
]

# The path of the star executable; wins over PATH, not over the add-on's preferences.
ENV_VAR = "STAR_RETARGET_STAR"
# ``star retarget --method``, ``--root`` and ``--feet`` choices (tests compare them with
# star_retarget's own tables): (value, label, description).
METHODS = (
    ("star", "STaR", "the STaR network: penetration- and consistency-aware"),
    ("star_optimize", "STaR + optimize", "the network, then a per-clip optimisation"),
    ("optimize", "Optimize", "a per-clip optimisation from the copied rotations"),
    ("copy", "Copy", "the source's joint rotations as they are"),
)
ROOT_POLICIES = (
    ("legs", "Legs", "the root path scaled by the leg-length ratio"),
    ("height", "Height", "the root path scaled by the height ratio (the paper's rule)"),
    ("in_place", "In place", "no horizontal root motion; the vertical scaled as Legs"),
    ("source", "Source", "the source's root motion unchanged"),
)
FEET_MODES = ("lock",)
_NOT_FOUND = (
    "star-retarget's 'star' command was not found: pip install star-retarget, or set its path "
    "in Preferences > Add-ons > STaR Retarget"
)


@dataclass(frozen=True)
class StarRun:
    """What one ``star retarget`` run hands back.

    Attributes:
        command: the argv that ran.
        summary: star's last line on stdout (what it did, foot skate, floor penetration).
    """

    command: list[str]
    summary: str


def find_star(preference: str = "") -> str:
    """The star executable: the preference if set, else $STAR_RETARGET_STAR, else PATH.

    Args:
        preference: the path from the add-on's preferences ("" when unset).
    Returns:
        The executable's path.
    Raises:
        RetargetError: if the one chosen is not an executable file, or none is on PATH.
    """
    for origin, given in (("preferences", preference), (ENV_VAR, os.environ.get(ENV_VAR, ""))):
        if given:
            path = os.path.abspath(os.path.expanduser(given))
            if not (os.path.isfile(path) and os.access(path, os.X_OK)):
                raise RetargetError(f"star in {origin} ({path}) is not an executable file")
            return path
    found = shutil.which("star")
    if found is None:
        raise RetargetError(_NOT_FOUND)
    return found


def retarget_command(
    star: str,
    source: str,
    target: str,
    output: str,
    *,
    method: str,
    root: str,
    feet_lock: bool,
    joint_map: str = "",
    strength: float = 1.0,
) -> list[str]:
    """The argv of ``star retarget SOURCE --target TARGET -o OUTPUT ...``.

    Args:
        star: the executable.
        source, target, output: the motion, the character and the result file.
        method, root: ``--method`` and ``--root``.
        feet_lock: ``--feet lock``.
        joint_map: ``--joint-map`` (a JSON file), or "" for none.
        strength: ``--option strength=S`` of ``star`` (how much of the network's correction);
            the other methods take no strength, and 1 is star's default.

    Raises:
        RetargetError: for a method or root policy that star does not have.
    """
    if method not in {m[0] for m in METHODS}:
        raise RetargetError(f"unknown method {method!r}")
    if root not in {r[0] for r in ROOT_POLICIES}:
        raise RetargetError(f"unknown root policy {root!r}")
    command = [star, "retarget", source, "--target", target, "-o", output]
    command += ["--method", method, "--root", root]
    command += ["--feet", "lock"] if feet_lock else []
    command += ["--option", f"strength={strength:g}"] if method == "star" and strength != 1 else []
    return command + (["--joint-map", joint_map] if joint_map else [])


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else ""


def run_star(command: list[str], timeout_s: float) -> StarRun:
    """Run star and wait for it.

    Args:
        command: from ``retarget_command``.
        timeout_s: the longest it may take; then it is killed.
    Returns:
        The run and star's summary line.
    Raises:
        RetargetError: with star's own error line when it fails, or saying it could not
            start or took longer than ``timeout_s``.
    """
    try:
        done = subprocess.run(
            command,
            capture_output=True,
            text=True,
            timeout=timeout_s,
            stdin=subprocess.DEVNULL,
            check=False,
        )
    except subprocess.TimeoutExpired as err:
        raise RetargetError(
            f"star retarget took longer than {timeout_s:g} s and was stopped: choose a shorter "
            "frame range, or raise the time limit in Preferences > Add-ons > STaR Retarget"
        ) from err
    except OSError as err:
        raise RetargetError(f"cannot run {command[0]}: {err.strerror or err}") from err
    if done.returncode != 0:
        line = _last_line(done.stderr) or f"exit status {done.returncode}, no message"
        raise RetargetError(line.removeprefix("star: error: "))
    return StarRun(command, _last_line(done.stdout))
