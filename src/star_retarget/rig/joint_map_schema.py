"""The schema of a user's joint-map file (``--joint-map FILE.json``), checked as it is read.

Every value is checked for its type and range here, so that a bad file is one line naming
the file, the key and the fix, never an error deep in the mapping. The rules are those of
``joint_maps.NameMap`` and ``joint_maps.JointMap``:

- ``joints``: canonical name -> a source joint name or a non-empty list of alternatives,
  each a non-empty string; no source joint may be the only candidate of two canonical joints.
- ``inserted``: canonical name -> a fraction in (0, 1), for a joint that is not mapped,
  has one canonical child, is not the root, and whose canonical neighbours are not inserted.
- ``strict``: a strict map names (or inserts) every canonical joint.
- ``cm_per_unit``: a finite length in ``CM_PER_UNIT_RANGE`` (1 µm to 1 km per unit).
- ``reference_frame``: a frame index, an integer in [0, ``MAX_REFERENCE_FRAME``].
- ``name``, ``about``: strings; ``rest``: "fold" or "align"; ``has_rest_frame``: a bool.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..core import CANONICAL_JOINTS, CANONICAL_PARENTS
from ..errors import StarInputError

__all__ = ["CM_PER_UNIT_RANGE", "MAX_REFERENCE_FRAME", "check_joint_map_document"]

CM_PER_UNIT_RANGE = (1e-4, 1e5)
MAX_REFERENCE_FRAME = 10**8  # 19 days at 60 fps: any larger index is a typo


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _joints(path: Path, joints: Mapping[str, Any]) -> None:
    candidates = {}
    for canonical, value in joints.items():
        names = [value] if isinstance(value, str) else value
        if not isinstance(names, list) or not names:
            raise StarInputError(
                path, f"joints.{canonical}: expected a joint name or a list of names, got {value!r}"
            )
        if bad := [n for n in names if not isinstance(n, str) or not n.strip()]:
            raise StarInputError(path, f"joints.{canonical}: {bad[0]!r} is not a joint name")
        candidates[canonical] = tuple(names)
    only: dict[str, str] = {}
    for canonical, names in candidates.items():
        if len(names) == 1 and (other := only.setdefault(names[0], canonical)) != canonical:
            raise StarInputError(
                path, f"joints: {other} and {canonical} are both the bone {names[0]!r}; "
                "a source joint drives one canonical joint",
            )  # fmt: skip


def _inserted(path: Path, inserted: Mapping[str, Any], joints: Mapping[str, Any]) -> None:
    for name, fraction in inserted.items():
        if name not in CANONICAL_JOINTS:
            raise StarInputError(path, f"inserted: {name!r} is not a canonical joint")
        if name in joints:
            raise StarInputError(path, f"inserted: {name} is mapped in joints as well")
        if not _is_number(fraction) or not 0.0 < fraction < 1.0:
            raise StarInputError(
                path, f"inserted.{name}: expected a fraction in (0, 1), got {fraction!r}"
            )
        c = CANONICAL_JOINTS.index(name)
        children = [CANONICAL_JOINTS[k] for k, p in enumerate(CANONICAL_PARENTS) if p == c]
        if c == 0 or len(children) != 1:
            raise StarInputError(path, f"inserted: {name} cannot be inserted (one bone only)")
        if CANONICAL_JOINTS[CANONICAL_PARENTS[c]] in inserted or children[0] in inserted:
            raise StarInputError(path, f"inserted: {name} needs mapped neighbours")


def check_joint_map_document(path: Path, document: Mapping[str, Any]) -> None:
    """Check a parsed joint-map document (keys already known to be ``NameMap``'s).

    Args:
        path: the file, for the message.
        document: the JSON object.
    Raises:
        StarInputError: one line naming the key and what it must be.
    """
    for key in ("name", "about"):
        if key in document and not isinstance(document[key], str):
            raise StarInputError(path, f"{key}: expected a string, got {document[key]!r}")
    for key in ("strict", "has_rest_frame"):
        if key in document and not isinstance(document[key], bool):
            raise StarInputError(path, f"{key}: expected true or false, got {document[key]!r}")
    joints = document["joints"]
    if unknown := sorted(k for k in joints if k not in CANONICAL_JOINTS):
        raise StarInputError(path, f"joints: {unknown[0]!r} is not a canonical joint")
    _joints(path, joints)
    inserted = document.get("inserted", {})
    if not isinstance(inserted, dict):
        raise StarInputError(path, f"inserted: expected an object, got {inserted!r}")
    _inserted(path, inserted, joints)
    if document.get("strict", False) and (
        absent := [c for c in CANONICAL_JOINTS if c not in joints and c not in inserted]
    ):
        raise StarInputError(
            path, f"a strict map names every canonical joint; missing: {', '.join(absent)}"
        )
    unit = document.get("cm_per_unit")
    low, high = CM_PER_UNIT_RANGE
    if unit is not None and not (_is_number(unit) and math.isfinite(unit) and low <= unit <= high):
        raise StarInputError(
            path, f"cm_per_unit: expected a number from {low:g} to {high:g}, got {unit!r}"
        )
    frame = document.get("reference_frame")
    is_index = isinstance(frame, int) and not isinstance(frame, bool)
    if frame is not None and not (is_index and 0 <= frame <= MAX_REFERENCE_FRAME):
        raise StarInputError(
            path, f"reference_frame: expected a frame index from 0 to {MAX_REFERENCE_FRAME:,}, "
            f"or null, got {frame!r}",
        )  # fmt: skip
