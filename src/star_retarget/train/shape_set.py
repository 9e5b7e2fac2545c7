"""The procedural 40-class shape set that pretrains the PCT shape encoder (Decision 9).

PCT's ModelNet40 weights are not available, so PCT is pretrained as a point-cloud classifier
on shapes made here: 14 primitives and 26 assemblies of primitives (furniture, vehicles,
figures, tools), each with random proportions. A sample is 1024 points drawn uniformly by
area from the shape's triangle surface, centred on their mean and scaled into the unit
sphere, as ModelNet40's point clouds are. Shapes stand upright (+Y) like the characters.

Every sample comes from its own generator, seeded by (seed, split, class, index), so a set
is the same whatever its size or the order in which it is made. Nothing here has seen a
retargeting character or loss: the encoder stays generic, as Decision 9 asks.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["CLASS_NAMES", "NUM_POINTS", "augment", "make_shape", "make_shape_set"]

NUM_POINTS = 1024
Mesh = tuple[np.ndarray, np.ndarray]  # (V, 3) float vertices, (F, 3) int triangles
Part = Callable[[np.random.Generator], list[Mesh]]

# ----------------------------------------------------------------------------- meshes


def _grid(f: Callable[[np.ndarray, np.ndarray], np.ndarray], nu: int, nv: int) -> Mesh:
    """Triangulate the parametric surface f(u, v) -> (..., 3) over [0, 1]²."""
    u, v = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    vertices = f(u, v).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (i * (nv + 1) + j).ravel()
    b, c, d = a + nv + 1, a + 1, a + nv + 2
    return vertices, np.concatenate([np.stack([a, b, c], 1), np.stack([c, b, d], 1)])


def _stack(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    return np.stack([x, y, z], axis=-1)


def ellipsoid(rx: float, ry: float, rz: float, top_only: bool = False) -> Mesh:
    """Ellipsoid surface (or its upper half, y >= 0), centred at the origin."""
    theta_max = 0.5 if top_only else 1.0

    def f(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        theta, phi = np.pi * theta_max * v, 2 * np.pi * u
        return _stack(
            rx * np.sin(theta) * np.cos(phi), ry * np.cos(theta), rz * np.sin(theta) * np.sin(phi)
        )

    return _grid(f, 24, 12)


def disc(r: float, y: float = 0.0) -> Mesh:
    """A horizontal disc of radius r at height y."""
    return _grid(
        lambda u, v: _stack(
            r * v * np.cos(2 * np.pi * u), y + 0 * u, r * v * np.sin(2 * np.pi * u)
        ),
        24,
        2,
    )


def frustum(r0: float, r1: float, h: float, caps: bool = True) -> Mesh:
    """Side of a vertical truncated cone from y = 0 (radius r0) to y = h (radius r1), with caps."""

    def f(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        r = r0 + (r1 - r0) * v
        return _stack(r * np.cos(2 * np.pi * u), h * v, r * np.sin(2 * np.pi * u))

    meshes = [_grid(f, 24, 4)]
    if caps:
        meshes += [disc(r0), disc(r1, h)] if r1 > 0 else [disc(r0)]
    return _merge(meshes)


def torus(big: float, small: float) -> Mesh:
    """A torus in the XZ plane: tube radius ``small`` around a circle of radius ``big``."""

    def f(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        a, b = 2 * np.pi * u, 2 * np.pi * v
        r = big + small * np.cos(b)
        return _stack(r * np.cos(a), small * np.sin(b), r * np.sin(a))

    return _grid(f, 32, 12)


def helix(radius: float, tube: float, turns: float, height: float) -> Mesh:
    """A helical tube rising along +Y."""

    def f(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        a, b = 2 * np.pi * turns * u, 2 * np.pi * v
        centre = _stack(radius * np.cos(a), height * u, radius * np.sin(a))
        radial = _stack(np.cos(a), 0 * a, np.sin(a))
        up = _stack(0 * a, 1 + 0 * a, 0 * a)
        return centre + tube * (np.cos(b)[..., None] * radial + np.sin(b)[..., None] * up)

    return _grid(f, 96, 8)


def box(sx: float, sy: float, sz: float) -> Mesh:
    """An axis-aligned box of full sizes (sx, sy, sz), centred at the origin."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    faces = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    )  # fmt: skip
    return corners * [sx / 2, sy / 2, sz / 2], faces


def polyhedron(vertices: np.ndarray) -> Mesh:
    """The convex hull surface of a few points (no interior point)."""
    from scipy.spatial import ConvexHull

    return vertices, ConvexHull(vertices).simplices


def _merge(meshes: list[Mesh]) -> Mesh:
    vertices, faces, offset = [], [], 0
    for v, f in meshes:
        vertices.append(v)
        faces.append(f + offset)
        offset += len(v)
    return np.concatenate(vertices), np.concatenate(faces)


def _rotation(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def place(
    mesh: Mesh, at: tuple[float, float, float] = (0, 0, 0), rot: np.ndarray | None = None
) -> Mesh:
    """Rotate ``mesh`` (matrix ``rot``) about the origin, then move it to ``at``."""
    v, f = mesh
    if rot is not None:
        v = v @ rot.T
    return v + np.asarray(at, float), f


def rod(a: tuple[float, float, float], b: tuple[float, float, float], r: float) -> Mesh:
    """A capped cylinder of radius r from point a to point b."""
    a_, b_ = np.asarray(a, float), np.asarray(b, float)
    axis = b_ - a_
    length = float(np.linalg.norm(axis))
    y = axis / length
    helper = np.array([1.0, 0, 0]) if abs(y[0]) < 0.9 else np.array([0, 0, 1.0])
    x = np.cross(helper, y)
    x /= np.linalg.norm(x)
    rot = np.stack([x, y, np.cross(x, y)], axis=1)  # columns: local x, y (the axis), z
    return place(frustum(r, r, length), tuple(a_), rot)


# ----------------------------------------------------------------------------- classes


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _sphere(g: np.random.Generator) -> list[Mesh]:
    return [ellipsoid(_u(g, 0.8, 1.2), _u(g, 0.8, 1.2), _u(g, 0.8, 1.2))]


def _box(g: np.random.Generator) -> list[Mesh]:
    return [box(_u(g, 0.5, 2), _u(g, 0.5, 2), _u(g, 0.5, 2))]


def _cylinder(g: np.random.Generator) -> list[Mesh]:
    r = _u(g, 0.3, 1)
    return [frustum(r, r, _u(g, 0.5, 2.5))]


def _cone(g: np.random.Generator) -> list[Mesh]:
    return [frustum(_u(g, 0.4, 1), 0.0, _u(g, 0.8, 2.5))]


def _torus(g: np.random.Generator) -> list[Mesh]:
    return [torus(1.0, _u(g, 0.15, 0.45))]


def _capsule(g: np.random.Generator) -> list[Mesh]:
    r, h = _u(g, 0.3, 0.7), _u(g, 0.8, 2.5)
    top = place(ellipsoid(r, r, r, top_only=True), (0, h, 0))
    bottom = place(ellipsoid(r, r, r, top_only=True), rot=_rotation("x", np.pi))
    return [frustum(r, r, h, caps=False), top, bottom]


def _hemisphere(g: np.random.Generator) -> list[Mesh]:
    r = _u(g, 0.7, 1.3)
    return [ellipsoid(r, _u(g, 0.5, 1.2), r, top_only=True), disc(r)]


def _pyramid(g: np.random.Generator) -> list[Mesh]:
    w, d, h = _u(g, 0.7, 1.5), _u(g, 0.7, 1.5), _u(g, 0.7, 2)
    base = [[x * w, 0, z * d] for x in (-1, 1) for z in (-1, 1)]
    return [polyhedron(np.array([*base, [0, h, 0]]))]


def _octahedron(g: np.random.Generator) -> list[Mesh]:
    a, b, c = _u(g, 0.6, 1.4), _u(g, 0.6, 1.6), _u(g, 0.6, 1.4)
    return [
        polyhedron(np.array([[a, 0, 0], [-a, 0, 0], [0, b, 0], [0, -b, 0], [0, 0, c], [0, 0, -c]]))
    ]


def _prism(g: np.random.Generator) -> list[Mesh]:
    w, h, d = _u(g, 0.5, 1.5), _u(g, 0.5, 1.5), _u(g, 0.8, 2.5)
    tri = [[-w, 0], [w, 0], [_u(g, -0.5, 0.5) * w, h]]
    return [polyhedron(np.array([[x, y, z] for x, y in tri for z in (-d / 2, d / 2)]))]


def _tetrahedron(g: np.random.Generator) -> list[Mesh]:
    base = np.array([[1, 0, 0], [-0.5, 0, 0.866], [-0.5, 0, -0.866]]) * _u(g, 0.7, 1.3)
    return [polyhedron(np.array([*base, [_u(g, -0.3, 0.3), _u(g, 0.8, 1.8), 0]]))]


def _bowl(g: np.random.Generator) -> list[Mesh]:
    r = _u(g, 0.8, 1.2)
    return [place(ellipsoid(r, _u(g, 0.4, 1.0), r, top_only=True), rot=_rotation("x", np.pi))]


def _spring(g: np.random.Generator) -> list[Mesh]:
    return [helix(_u(g, 0.5, 1), _u(g, 0.08, 0.2), _u(g, 2, 6), _u(g, 1, 3))]


def _tube(g: np.random.Generator) -> list[Mesh]:
    r = _u(g, 0.3, 1)
    return [frustum(r, r, _u(g, 0.5, 2.5), caps=False)]


def _table(g: np.random.Generator) -> list[Mesh]:
    w, d, h, t, leg = (
        _u(g, 1, 2.5),
        _u(g, 0.6, 1.5),
        _u(g, 0.6, 1.2),
        _u(g, 0.04, 0.12),
        _u(g, 0.03, 0.08),
    )
    legs = [
        rod(
            (x * (w / 2 - 0.1), 0, z * (d / 2 - 0.1)),
            (x * (w / 2 - 0.1), h, z * (d / 2 - 0.1)),
            leg,
        )
        for x in (-1, 1)
        for z in (-1, 1)
    ]
    return [place(box(w, t, d), (0, h + t / 2, 0)), *legs]


def _chair(g: np.random.Generator) -> list[Mesh]:
    w, h, back, leg = _u(g, 0.5, 0.9), _u(g, 0.4, 0.6), _u(g, 0.4, 0.9), _u(g, 0.02, 0.05)
    legs = [
        rod((x * w / 2.2, 0, z * w / 2.2), (x * w / 2.2, h, z * w / 2.2), leg)
        for x in (-1, 1)
        for z in (-1, 1)
    ]
    return [
        place(box(w, 0.06, w), (0, h, 0)),
        place(box(w, back, 0.05), (0, h + back / 2, -w / 2)),
        *legs,
    ]


def _stool(g: np.random.Generator) -> list[Mesh]:
    r, h, leg = _u(g, 0.3, 0.6), _u(g, 0.5, 1.2), _u(g, 0.02, 0.06)
    legs = [
        rod((r * np.cos(a), 0, r * np.sin(a)), (0.7 * r * np.cos(a), h, 0.7 * r * np.sin(a)), leg)
        for a in np.arange(3) * 2 * np.pi / 3
    ]
    return [place(frustum(r, r, 0.06), (0, h, 0)), *legs]


def _lamp(g: np.random.Generator) -> list[Mesh]:
    h, shade = _u(g, 1, 2), _u(g, 0.3, 0.6)
    return [
        frustum(_u(g, 0.2, 0.4), _u(g, 0.1, 0.2), 0.05),
        rod((0, 0, 0), (0, h, 0), 0.03),
        place(
            frustum(shade, shade * _u(g, 0.3, 0.6), _u(g, 0.3, 0.6), caps=False), (0, h * 0.85, 0)
        ),
    ]


def _mushroom(g: np.random.Generator) -> list[Mesh]:
    h, cap = _u(g, 0.5, 1.2), _u(g, 0.5, 1)
    return [
        frustum(_u(g, 0.1, 0.25), _u(g, 0.08, 0.2), h),
        place(ellipsoid(cap, _u(g, 0.3, 0.7), cap, top_only=True), (0, h, 0)),
        disc(cap, h),
    ]


def _snowman(g: np.random.Generator) -> list[Mesh]:
    r, y, meshes = _u(g, 0.5, 0.7), 0.0, []
    for _ in range(3):
        meshes.append(place(ellipsoid(r, r, r), (0, y + r, 0)))
        y, r = y + 1.8 * r, r * _u(g, 0.6, 0.8)
    return meshes


def _dumbbell(g: np.random.Generator) -> list[Mesh]:
    r, L = _u(g, 0.25, 0.5), _u(g, 1, 2)
    return [
        place(ellipsoid(r, r, r), (-L / 2, 0, 0)),
        place(ellipsoid(r, r, r), (L / 2, 0, 0)),
        rod((-L / 2, 0, 0), (L / 2, 0, 0), r * _u(g, 0.15, 0.35)),
    ]


def _hammer(g: np.random.Generator) -> list[Mesh]:
    L, head = _u(g, 1, 2), _u(g, 0.4, 0.9)
    return [
        rod((0, 0, 0), (0, L, 0), _u(g, 0.03, 0.07)),
        place(box(head, _u(g, 0.1, 0.25), _u(g, 0.1, 0.25)), (0, L, 0)),
    ]


def _cross(g: np.random.Generator) -> list[Mesh]:
    t = _u(g, 0.1, 0.3)
    return [box(_u(g, 1, 2), t, t), box(t, _u(g, 1, 2), t), box(t, t, _u(g, 1, 2))]


def _l_shape(g: np.random.Generator) -> list[Mesh]:
    a, b, t = _u(g, 1, 2), _u(g, 0.6, 1.5), _u(g, 0.15, 0.4)
    return [place(box(t, a, t), (0, a / 2, 0)), place(box(b, t, t), (b / 2, t / 2, 0))]


def _t_shape(g: np.random.Generator) -> list[Mesh]:
    a, b, t = _u(g, 1, 2), _u(g, 1, 2), _u(g, 0.15, 0.4)
    return [place(box(t, a, t), (0, a / 2, 0)), place(box(b, t, t), (0, a, 0))]


def _airplane(g: np.random.Generator) -> list[Mesh]:
    L, span, r = _u(g, 1.5, 2.5), _u(g, 1.5, 3), _u(g, 0.1, 0.2)
    return [
        rod((0, 0, -L / 2), (0, 0, L / 2), r),
        place(box(span, 0.03, _u(g, 0.2, 0.5)), (0, 0, _u(g, -0.1, 0.3))),
        place(box(span * 0.35, 0.03, 0.15), (0, 0, -L / 2 + 0.1)),
        place(box(0.03, _u(g, 0.2, 0.5), 0.15), (0, 0.2, -L / 2 + 0.1)),
    ]


def _car(g: np.random.Generator) -> list[Mesh]:
    L, w, h, r = _u(g, 1.5, 2.5), _u(g, 0.7, 1), _u(g, 0.3, 0.5), _u(g, 0.15, 0.25)
    wheels = [
        place(frustum(r, r, 0.12), (x * L / 3, r, z * w / 2), _rotation("x", np.pi / 2))
        for x in (-1, 1)
        for z in (-1, 1)
    ]
    return [
        place(box(L, h, w), (0, r + h / 2, 0)),
        place(box(L * _u(g, 0.4, 0.6), h * 0.8, w * 0.9), (0, r + h * 1.4, 0)),
        *wheels,
    ]


def _humanoid(g: np.random.Generator) -> list[Mesh]:
    leg, torso, arm, limb = _u(g, 0.7, 1), _u(g, 0.5, 0.8), _u(g, 0.5, 0.9), _u(g, 0.05, 0.1)
    hip, shoulder = leg, leg + torso
    spread = _u(g, 0.0, 0.8)  # 0: T-pose, larger: arms down towards an A-pose
    dx, dy = arm * np.cos(spread), -arm * np.sin(spread)
    return [
        place(box(_u(g, 0.25, 0.45), torso, _u(g, 0.15, 0.25)), (0, hip + torso / 2, 0)),
        place(ellipsoid(*(3 * [_u(g, 0.1, 0.16)])), (0, shoulder + 0.15, 0)),
        *[rod((s * 0.1, hip, 0), (s * 0.12, 0, 0), limb) for s in (-1, 1)],
        *[
            rod(
                (s * 0.2, shoulder - 0.05, 0), (s * (0.2 + dx), shoulder - 0.05 + dy, 0), limb * 0.8
            )
            for s in (-1, 1)
        ],
    ]


def _quadruped(g: np.random.Generator) -> list[Mesh]:
    L, h, r = _u(g, 1, 1.8), _u(g, 0.4, 0.9), _u(g, 0.15, 0.3)
    legs = [
        rod((x * L / 2.4, h, z * r * 0.7), (x * L / 2.4, 0, z * r * 0.7), r * 0.25)
        for x in (-1, 1)
        for z in (-1, 1)
    ]
    neck = rod((L / 2, h, 0), (L / 2 + 0.2, h + _u(g, 0.2, 0.6), 0), r * 0.4)
    return [
        place(ellipsoid(L / 2, r, r), (0, h, 0)),
        neck,
        place(ellipsoid(r * 0.8, r * 0.6, r * 0.6), (L / 2 + 0.3, h + 0.5, 0)),
        *legs,
    ]


def _bottle(g: np.random.Generator) -> list[Mesh]:
    r, h, neck = _u(g, 0.3, 0.6), _u(g, 0.8, 1.6), _u(g, 0.08, 0.15)
    return [
        frustum(r, r, h),
        place(frustum(r, neck, _u(g, 0.15, 0.4), caps=False), (0, h, 0)),
        place(frustum(neck, neck, _u(g, 0.2, 0.5)), (0, h + 0.3, 0)),
    ]


def _mug(g: np.random.Generator) -> list[Mesh]:
    r, h = _u(g, 0.4, 0.7), _u(g, 0.6, 1.3)
    handle = place(torus(h * 0.3, 0.05), (r + h * 0.2, h / 2, 0), _rotation("x", np.pi / 2))
    return [frustum(r, r, h, caps=False), disc(r), handle]


def _arrow(g: np.random.Generator) -> list[Mesh]:
    L, head = _u(g, 1.5, 3), _u(g, 0.15, 0.3)
    return [
        rod((0, 0, 0), (0, L, 0), _u(g, 0.03, 0.08)),
        place(frustum(head, 0.0, head * _u(g, 1.5, 3)), (0, L, 0)),
    ]


def _house(g: np.random.Generator) -> list[Mesh]:
    w, d, h, roof = _u(g, 1, 2), _u(g, 1, 2), _u(g, 0.6, 1.2), _u(g, 0.3, 0.9)
    ridge = np.array(
        [[x, y, z] for x, y in ((-w / 2, h), (w / 2, h), (0, h + roof)) for z in (-d / 2, d / 2)]
    )
    return [place(box(w, h, d), (0, h / 2, 0)), polyhedron(ridge)]


def _rocket(g: np.random.Generator) -> list[Mesh]:
    r, h = _u(g, 0.15, 0.3), _u(g, 1.5, 2.5)
    fins = [
        place(box(0.03, 0.4, 0.3), (r * np.cos(a), 0.2, r * np.sin(a)), _rotation("y", -a))
        for a in np.arange(3) * 2 * np.pi / 3
    ]
    return [frustum(r, r, h), place(frustum(r, 0.0, _u(g, 0.3, 0.7)), (0, h, 0)), *fins]


def _tree(g: np.random.Generator) -> list[Mesh]:
    trunk, crown = _u(g, 0.3, 0.8), _u(g, 0.4, 0.9)
    meshes = [frustum(_u(g, 0.05, 0.12), 0.05, trunk)]
    for k in range(int(g.integers(1, 4))):
        meshes.append(
            place(frustum(crown * (1 - 0.2 * k), 0.0, crown * 1.2), (0, trunk + 0.5 * k * crown, 0))
        )
    return meshes


def _star(g: np.random.Generator) -> list[Mesh]:
    L, r = _u(g, 0.6, 1.2), _u(g, 0.1, 0.3)
    rotations = [
        np.eye(3),
        _rotation("x", np.pi),
        _rotation("z", np.pi / 2),
        _rotation("z", -np.pi / 2),
        _rotation("x", np.pi / 2),
        _rotation("x", -np.pi / 2),
    ]
    return [place(frustum(r, 0.0, L), rot=m) for m in rotations]


def _beads(g: np.random.Generator) -> list[Mesh]:
    n, r = int(g.integers(6, 11)), _u(g, 0.1, 0.25)
    return [
        place(ellipsoid(r, r, r), (np.cos(a), 0, np.sin(a))) for a in np.arange(n) * 2 * np.pi / n
    ]


def _stairs(g: np.random.Generator) -> list[Mesh]:
    n, step, w = int(g.integers(3, 7)), _u(g, 0.15, 0.35), _u(g, 0.6, 1.5)
    return [
        place(box(w, step * (k + 1), step), (0, step * (k + 1) / 2, k * step)) for k in range(n)
    ]


def _arch(g: np.random.Generator) -> list[Mesh]:
    w, h, t = _u(g, 1, 2), _u(g, 1, 2), _u(g, 0.1, 0.3)
    return [
        place(box(t, h, t), (-w / 2, h / 2, 0)),
        place(box(t, h, t), (w / 2, h / 2, 0)),
        place(box(w + t, t, t), (0, h, 0)),
    ]


def _fan(g: np.random.Generator) -> list[Mesh]:
    L, n = _u(g, 0.6, 1.2), int(g.integers(2, 6))
    blades = [
        place(
            box(L, 0.03, _u(g, 0.15, 0.3)),
            (L / 2 * np.cos(a), 0, L / 2 * np.sin(a)),
            _rotation("y", -a),
        )
        for a in np.arange(n) * 2 * np.pi / n
    ]
    return [place(frustum(0.1, 0.1, 0.2), (0, -0.1, 0)), *blades]


CLASSES: tuple[tuple[str, Part], ...] = (
    ("sphere", _sphere), ("box", _box), ("cylinder", _cylinder), ("cone", _cone),
    ("torus", _torus), ("capsule", _capsule), ("hemisphere", _hemisphere),
    ("pyramid", _pyramid), ("octahedron", _octahedron), ("prism", _prism),
    ("tetrahedron", _tetrahedron), ("bowl", _bowl), ("spring", _spring),
    ("tube", _tube),
    ("table", _table), ("chair", _chair), ("stool", _stool), ("lamp", _lamp),
    ("mushroom", _mushroom), ("snowman", _snowman), ("dumbbell", _dumbbell),
    ("hammer", _hammer), ("cross", _cross), ("l_shape", _l_shape), ("t_shape", _t_shape),
    ("airplane", _airplane), ("car", _car), ("humanoid", _humanoid),
    ("quadruped", _quadruped), ("bottle", _bottle), ("mug", _mug), ("arrow", _arrow),
    ("house", _house), ("rocket", _rocket), ("tree", _tree), ("star", _star),
    ("beads", _beads), ("stairs", _stairs), ("arch", _arch), ("fan", _fan),
)  # fmt: skip
CLASS_NAMES: tuple[str, ...] = tuple(name for name, _ in CLASSES)

# ----------------------------------------------------------------------------- sampling


def sample_surface(mesh: Mesh, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform by area on a triangle mesh: (n, 3)."""
    vertices, faces = mesh
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    tri = rng.choice(len(faces), size=n, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n))[:, None], rng.random(n)[:, None]
    return (1 - r1) * a[tri] + r1 * (1 - r2) * b[tri] + r1 * r2 * c[tri]


def make_shape(label: int, rng: np.random.Generator, num_points: int = NUM_POINTS) -> np.ndarray:
    """One sample of class ``label``: (num_points, 3) float32, centred, inside the unit sphere."""
    points = sample_surface(_merge(CLASSES[label][1](rng)), num_points, rng)
    points -= points.mean(axis=0)
    points /= np.linalg.norm(points, axis=1).max()
    return points.astype(np.float32)


def make_shape_set(
    seed: int, split: int, per_class: int, num_points: int = NUM_POINTS
) -> tuple[np.ndarray, np.ndarray]:
    """``per_class`` samples of each of the 40 classes.

    Args:
        seed: the generator seed (stored with the pretrained weights).
        split: 0 for training, 1 for validation; the two never share a generator.
        per_class: samples per class.
        num_points: points per sample.
    Returns:
        (40·per_class, num_points, 3) float32 points and (40·per_class,) int64 labels,
        class-major.
    """
    points, labels = [], []
    for label in range(len(CLASSES)):
        for index in range(per_class):
            points.append(
                make_shape(label, np.random.default_rng([seed, split, label, index]), num_points)
            )
            labels.append(label)
    return np.stack(points), np.asarray(labels, dtype=np.int64)


def augment(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """PCT's training augmentation of a batch (B, N, 3): a random anisotropic scale in
    [2/3, 3/2] and translation in [-0.2, 0.2] per sample, and the points shuffled."""
    B, N, _ = points.shape
    scale = rng.uniform(2 / 3, 3 / 2, size=(B, 1, 3))
    shift = rng.uniform(-0.2, 0.2, size=(B, 1, 3))
    order = np.argsort(rng.random((B, N)), axis=1)
    shuffled = np.take_along_axis(points, order[:, :, None], axis=1)
    return (shuffled * scale + shift).astype(np.float32)
