"""When to use which method: the table of ``star retarget --help`` and ``star demo --help``.

Every figure is a measurement written down elsewhere, never made up here: the full
benchmark's pooled rows (``star evaluate``, bench/mixamo_v1.yaml, 400 pairs, 1,319 windows),
star's from the packaged model card (``model/weights/star_v3.md``), copy's and
star_optimize's from docs/benchmark.md and docs/methods.md, optimize's from
docs/feet-and-root.md (its per-subset run); the times per 120-frame clip from
docs/results/speed.md (``benchmarks/infer_speed.py``, ``benchmarks/optimize_clips.py``).
docs/methods.md has the same table with its sources and says why star is the default.
"""

from __future__ import annotations

__all__ = ["METHOD_GUIDE"]

METHOD_GUIDE = """\
which method (full benchmark: 400 pairs, 1,319 windows; s per 120-frame clip, 2-core CPU):
  method         Pen %  MSE_lc          Curv  s         use it for
  copy           7.86   0.0172          7.58  0.002     the source's own rotations
  star           4.83   0.0218 (1.27x)  7.82  0.48      the default: less Pen, never more
                                                        than copy per window, more
                                                        correction on broader builds
  optimize       6.00   0.0174 (1.01x)  7.59  3-3.5     never more Pen than copy
  star_optimize  5.49   0.0177 (1.03x)  7.77  1.4       the best: never more Pen than copy,
                                                        near its pose
Pen: % of limb vertices inside the body (lower is better). MSE_lc: the local pose's
distance from Mixamo's own retargeting, over the height (x: against copy's). Curv: limb
acceleration, m/s². star is the default: the packaged network (star_v3) scales its limb
correction to the target's build and keeps it on a window only where it cuts copy's Pen by
15 % or more, so no method raised Pen above copy's on any of the 1,115 windows."""
