"""How far each clip's folded rest skeleton is from its character file's ``skeleton``.

For every r2et_demo and SAN clip: the largest difference between the clip's folded
22-joint rest offsets (Decision 1) and the npz character's offsets over joints 1..21, as
the largest absolute coordinate difference and as the largest per-joint distance (cm).
The root row (the hips' rest position) is left out because it is the clip's placement;
its distance is printed separately. SAN rigs map to characters as Aj=AJ,
BigVegas=Big_Vegas, Kaya=Kaya, Goblin_m=Goblin_D_Shareyko, Mousey_m=Mousey; Mremireh_m
and Vampire_m have no character file.

Run: python benchmarks/rest_skeletons.py [DATA_ROOT]  (default ../shared/data)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from star_retarget import io

SAN_CHARACTERS = {
    "Aj": "AJ",
    "BigVegas": "Big_Vegas",
    "Kaya": "Kaya",
    "Goblin_m": "Goblin_D_Shareyko",
    "Mousey_m": "Mousey",
}


def rest_skeleton_rows(data_root: Path) -> list[tuple[str, str, str, float, float, float]]:
    """Per clip: (set, rig, clip, max |coordinate difference| cm and max joint distance cm
    over joints 1..21, root-row distance cm)."""
    mixamo = data_root / "mixamo"
    characters: dict[str, np.ndarray] = {}
    rows = []
    for folder, rig_map in (("r2et_demo", None), ("san", SAN_CHARACTERS)):
        for rig_dir in sorted((mixamo / "motions" / folder).iterdir()):
            if not rig_dir.is_dir():
                continue
            name = rig_dir.name if rig_map is None else rig_map.get(rig_dir.name)
            if name is None:
                continue
            if name not in characters:
                path = mixamo / "characters" / f"{name}.npz"
                characters[name] = io.load_character(path).skeleton.offsets_cm
            reference = characters[name]
            for clip in sorted(rig_dir.glob("*.bvh.gz")):
                offsets = io.load_motion(clip).skeleton.offsets_cm
                difference = offsets - reference  # (22, 3) cm
                distance = np.linalg.norm(difference, axis=1)  # (22,) cm
                rows.append(
                    (folder, rig_dir.name, clip.name[: -len(".bvh.gz")],
                     float(np.abs(difference[1:]).max()), float(distance[1:].max()),
                     float(distance[0]))
                )  # fmt: skip
    return rows


def main() -> None:
    data_root = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("../shared/data")
    rows = rest_skeleton_rows(data_root)
    header = ("set", "rig", "clip", "max |d| cm", "max joint cm", "root cm")
    print("{:<10} {:<14} {:<36} {:>10} {:>12} {:>8}".format(*header))
    for folder, rig, clip, coordinate, joint, root in rows:
        print(
            f"{folder:<10} {rig:<14} {clip[:36]:<36} {coordinate:10.4f} {joint:12.4f} {root:8.4f}"
        )
    print()
    print(f"{'rig':<14} {'clips':>5} {'min':>8} {'median':>8} {'max':>8}  (max |d| cm)")
    for rig in dict.fromkeys(row[1] for row in rows):
        values = np.array([row[3] for row in rows if row[1] == rig])
        print(
            f"{rig:<14} {len(values):5d} {values.min():8.4f} "
            f"{np.median(values):8.4f} {values.max():8.4f}"
        )


if __name__ == "__main__":
    main()
