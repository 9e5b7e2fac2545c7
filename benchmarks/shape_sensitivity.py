"""Does ``--method star`` depend on the target's build? Its residual over Copy onto the
slimmest and the broadest shared Mixamo character.

Run: python benchmarks/shape_sensitivity.py [--checkpoint FILE] [--swap] [--all]

The targets are the characters of ``../shared/data/mixamo/characters`` with the lowest and
the highest ``build_index``, XBot excluded (its mesh binds 15 of the 22 joints, and the
protocol leaves it out of Pen). ``CLIPS`` is a fixed set of source clips, each a fixed window
of ``WINDOW_FRAMES``, retargeted with their own source characters through the public API
(``retarget``, one ``build_method`` for all). The residual of a target is the mean rotation
angle between Q_B(star) and Q_B(copy) over the 10 limb joints (``LIMB_JOINTS``) and every
frame of every clip, in degrees. A network that ignores the target's build gives the two
targets one residual; one that has learned that a broad body needs its arms further from
its torso gives the broad target the larger one. The figure of merit is the relative
difference |r_broad - r_slim| / mean(r_broad, r_slim).

``--swap`` also retargets onto each target with the other's shape code (``--option
target_code=FILE``). The network sees only Q_A and the two codes, so a swapped run gives the
other target's residual: the difference is all the code's.

``--all`` also prints the residual onto every shared character (XBot included), seen or
unseen in training, by build.
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch

from star_retarget.core import LIMB_JOINTS, Character, Motion
from star_retarget.data.build import build_index
from star_retarget.geometry import quat_angle, quat_conjugate, quat_mul
from star_retarget.retarget import (
    RetargetMethod,
    build_method,
    load_character,
    load_motion,
    retarget,
)

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "mixamo"
EXCLUDED = ("XBot",)  # binds 15 of 22 joints; out of Pen by the protocol
WINDOW_FRAMES = 120  # 2 s at 60 fps
# (clip under motions/, its source character, first frame of the window): four dances and
# a pitch by three sources of middling build, none of them a target.
CLIPS: tuple[tuple[str, str, int], ...] = (
    ("r2et_demo/Ortiz/Salsa Dancing.bvh.gz", "Ortiz", 60),
    ("r2et_demo/Ortiz/Hip Hop Dancing.bvh.gz", "Ortiz", 200),
    ("r2et_demo/Sporty_Granny/House Dancing.bvh.gz", "Sporty_Granny", 300),
    ("san/Kaya/Baseball Pitching.bvh.gz", "Kaya", 120),
)


@dataclass(frozen=True)
class Sensitivity:
    """Residuals over Copy onto the slimmest and the broadest character.

    Attributes:
        slim, broad: the two target characters' names.
        slim_index, broad_index: their ``build_index``.
        slim_deg, broad_deg: mean limb-joint angle between star and Copy, degrees.
    """

    slim: str
    broad: str
    slim_index: float
    broad_index: float
    slim_deg: float
    broad_deg: float

    @property
    def relative_difference(self) -> float:
        """|r_broad - r_slim| / mean(r_broad, r_slim), a fraction."""
        mean = 0.5 * (self.slim_deg + self.broad_deg)
        return abs(self.broad_deg - self.slim_deg) / mean if mean > 0 else 0.0


def _ranked(data: Path) -> list[tuple[float, Path, Character]]:
    """(build_index, file, character) of every shared character but ``EXCLUDED``, slim first."""
    paths = [p for p in sorted((data / "characters").glob("*.npz")) if p.stem not in EXCLUDED]
    return sorted(((build_index(c), p, c) for p in paths for c in [load_character(p)]),
                  key=lambda entry: entry[:2])  # fmt: skip


def build_extremes(data: Path = DATA) -> tuple[tuple[Character, float], tuple[Character, float]]:
    """The slimmest and the broadest character by ``build_index``, each with its index."""
    ranked = _ranked(data)
    (slim_index, _, slim), (broad_index, _, broad) = ranked[0], ranked[-1]
    return (slim, slim_index), (broad, broad_index)


def source_clips(
    data: Path = DATA, clips: Sequence[tuple[str, str, int]] = CLIPS
) -> list[tuple[Motion, Character]]:
    """Each clip's window with its source character."""
    sources: dict[str, Character] = {}
    out = []
    for name, source, start in clips:
        if source not in sources:
            sources[source] = load_character(data / "characters" / f"{source}.npz")
        motion = load_motion(data / "motions" / name).slice(start, start + WINDOW_FRAMES)
        out.append((motion, sources[source]))
    return out


def limb_residual_deg(star: Motion, copy: Motion) -> float:
    """Mean angle between two results' limb-joint rotations over all frames, degrees."""
    q_star = torch.tensor(star.rotations[:, list(LIMB_JOINTS)], dtype=torch.float64)
    q_copy = torch.tensor(copy.rotations[:, list(LIMB_JOINTS)], dtype=torch.float64)
    return float(torch.rad2deg(quat_angle(quat_mul(quat_conjugate(q_copy), q_star))).mean())


def residual_deg(
    clips: Sequence[tuple[Motion, Character]], target: Character, method: RetargetMethod
) -> float:
    """Mean limb residual of ``method`` over Copy onto ``target``, over all clips' frames
    (the clips have one length, so the mean of the clip means)."""
    return statistics.fmean(
        limb_residual_deg(
            retarget(motion, source, target, method),
            retarget(motion, source, target, "copy"),
        )
        for motion, source in clips
    )


def measure(
    checkpoint: Path | None = None,
    data: Path = DATA,
    clips: Sequence[tuple[str, str, int]] = CLIPS,
) -> Sensitivity:
    """The residuals of ``star`` (the packaged model, or ``checkpoint``) onto both extremes."""
    (slim, slim_index), (broad, broad_index) = build_extremes(data)
    windows = source_clips(data, clips)
    method = build_method("star", checkpoint)
    return Sensitivity(
        slim.name,
        broad.name,
        slim_index,
        broad_index,
        residual_deg(windows, slim, method),
        residual_deg(windows, broad, method),
    )


def _print_swap(checkpoint: Path | None) -> None:
    ranked = _ranked(DATA)
    (_, slim_path, slim), (_, broad_path, broad) = ranked[0], ranked[-1]
    windows = source_clips()
    print("--swap: each target with the other's shape code")
    for target, other, other_path in ((slim, broad, broad_path), (broad, slim, slim_path)):
        method = build_method("star", checkpoint, {"target_code": str(other_path)})
        r = residual_deg(windows, target, method)
        print(f"  {target.name:14} with {other.name}'s code: residual {r:.4f} deg")


SEEN = ("AJ", "Big_Vegas", "Goblin_D_Shareyko", "Kaya", "Mousey", "Peasant_Man",
        "Warrok_W_Kurniawan")  # Decision 12's training targets  # fmt: skip


def _print_all(checkpoint: Path | None) -> None:
    windows = source_clips()
    method = build_method("star", checkpoint)
    print("--all: every character, by build")
    characters = [load_character(p) for p in sorted((DATA / "characters").glob("*.npz"))]
    for character in sorted(characters, key=build_index):
        seen = "seen" if character.name in SEEN else "unseen"
        r = residual_deg(windows, character, method)
        print(f"  {character.name:20} {seen:6} build {build_index(character):.3f}  "
              f"residual {r:6.2f} deg")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, help="model file (default: the packaged one)")
    parser.add_argument("--swap", action="store_true", help="also swap the targets' codes")
    parser.add_argument("--all", action="store_true", help="also every shared character")
    args = parser.parse_args()
    result = measure(args.checkpoint)
    print(f"{len(CLIPS)} clips x {WINDOW_FRAMES} frames, {len(LIMB_JOINTS)} limb joints")
    print(f"{'target':14} {'build_index':>11} {'residual deg':>13}")
    print(f"{result.slim:14} {result.slim_index:11.4f} {result.slim_deg:13.4f}  (slimmest)")
    print(f"{result.broad:14} {result.broad_index:11.4f} {result.broad_deg:13.4f}  (broadest)")
    if result.slim_deg == result.broad_deg:
        smaller = "neither (equal)"
    else:
        smaller = result.slim if result.slim_deg < result.broad_deg else result.broad
    print(
        f"|r_broad - r_slim| / mean = {100 * result.relative_difference:.2f} %; "
        f"smaller residual: {smaller}"
    )
    if args.swap:
        _print_swap(args.checkpoint)
    if args.all:
        _print_all(args.checkpoint)


if __name__ == "__main__":
    main()
