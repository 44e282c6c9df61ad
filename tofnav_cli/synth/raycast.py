"""Ray casting against scene surfaces: triangle meshes in open3d's RaycastingScene (Embree).

A scene is a list of :class:`Surface` (a triangle mesh with one label and an albedo, constant or a
texture function of the hit point). :func:`cast` returns, per ray, the range, the surface normal,
the albedo and the label of the first surface hit. The primitive builders (rectangle, box, vertical
cylinder, ground with rectangular holes, hole pit, ramp) make the meshes; callers with their own
geometry (a calibration board: a rectangle with a texture) use the same :func:`cast`.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
Texture = Callable[[Array], Array]  # N x 3 world hit points -> N albedos

LABEL_NONE = 0
LABEL_GROUND = 1
LABEL_OBSTACLE = 2
LABEL_HOLE = 3
LABEL_CODES = {"none": LABEL_NONE, "ground": LABEL_GROUND, "obstacle": LABEL_OBSTACLE, "hole": LABEL_HOLE}


@dataclass
class Surface:
    """One triangle mesh with a label code and an albedo (``texture`` overrides ``albedo`` when set)."""

    name: str
    vertices: Array  # V x 3 world coordinates
    triangles: npt.NDArray[np.int64]  # T x 3 vertex indices
    label: int
    albedo: float = 0.5
    texture: Texture | None = None


@dataclass
class Hits:
    """First hit of every ray; ``range`` is inf and ``label`` 0 where a ray hits nothing."""

    range: npt.NDArray[np.float32]  # metres along the (unit) ray
    normal: npt.NDArray[np.float32]  # N x 3 unit normals facing the ray origin, 0 where no hit
    albedo: npt.NDArray[np.float32]
    label: npt.NDArray[np.uint8]
    surface: npt.NDArray[np.int32]  # index into the geometry's surfaces, -1 where no hit
    cos_incidence: npt.NDArray[np.float32]  # |n . d|, 0 where no hit

    @property
    def hit(self) -> npt.NDArray[np.bool_]:
        out: npt.NDArray[np.bool_] = self.surface >= 0
        return out


@dataclass
class SceneGeometry:
    """Surfaces merged into one mesh; the Embree scene is built on first use."""

    surfaces: list[Surface]
    _scene: Any = field(default=None, init=False, repr=False)
    _tri_surface: npt.NDArray[np.int32] | None = field(default=None, init=False, repr=False)

    def _build(self) -> None:
        import open3d as o3d

        vertices, triangles, owners = [], [], []
        offset = 0
        for index, surface in enumerate(self.surfaces):
            vertices.append(np.asarray(surface.vertices, np.float32))
            triangles.append(np.asarray(surface.triangles, np.int64) + offset)
            owners.append(np.full(len(surface.triangles), index, np.int32))
            offset += len(surface.vertices)
        scene = o3d.t.geometry.RaycastingScene()
        if vertices:
            mesh = o3d.t.geometry.TriangleMesh()
            mesh.vertex.positions = o3d.core.Tensor(np.concatenate(vertices))  # type: ignore[call-overload]
            mesh.triangle.indices = o3d.core.Tensor(np.concatenate(triangles).astype(np.int32))  # type: ignore[call-overload]
            scene.add_triangles(mesh)
        self._scene = scene
        self._tri_surface = np.concatenate(owners) if owners else np.zeros(0, np.int32)
        self._labels = np.array([s.label for s in self.surfaces], np.uint8)
        self._albedos = np.array([s.albedo for s in self.surfaces], np.float32)

    def cast_raw(self, rays: npt.NDArray[np.float32]) -> dict[str, Any]:
        if self._scene is None:
            self._build()
        import open3d as o3d

        answer = self._scene.cast_rays(o3d.core.Tensor(rays), nthreads=2)  # type: ignore[call-overload]
        return {key: answer[key].numpy() for key in ("t_hit", "primitive_ids", "primitive_normals")}


def cast(geometry: SceneGeometry, origins: npt.ArrayLike, dirs: npt.ArrayLike, max_range: float = np.inf) -> Hits:
    """Cast rays (N x 3 origins or one 3-vector, N x 3 unit directions); hits past ``max_range`` dropped.

    Args:
        geometry: the surfaces.
        origins: ray origins in world coordinates.
        dirs: unit ray directions.
        max_range: farthest hit kept (metres).
    """
    d = np.asarray(dirs, np.float32).reshape(-1, 3)
    o = np.broadcast_to(np.asarray(origins, np.float32), d.shape)
    raw = geometry.cast_raw(np.concatenate([o, d], axis=1))
    t = raw["t_hit"].astype(np.float32)
    hit = np.isfinite(t) & (t <= max_range)
    assert geometry._tri_surface is not None
    prim = raw["primitive_ids"]
    surface = np.full(d.shape[0], -1, np.int32)
    surface[hit] = geometry._tri_surface[prim[hit]]
    normal = raw["primitive_normals"].astype(np.float32)
    cosi = np.einsum("ij,ij->i", normal, d)
    normal *= -np.sign(cosi)[:, np.newaxis]  # face the origin
    cosi = np.abs(cosi)
    label = np.zeros(d.shape[0], np.uint8)
    albedo = np.zeros(d.shape[0], np.float32)
    label[hit] = geometry._labels[surface[hit]]
    albedo[hit] = geometry._albedos[surface[hit]]
    for index, surf in enumerate(geometry.surfaces):
        if surf.texture is None:
            continue
        sel = np.flatnonzero(surface == index)
        if sel.size:
            points = o[sel].astype(np.float64) + d[sel].astype(np.float64) * t[sel, np.newaxis]
            albedo[sel] = surf.texture(points)
    t = np.where(hit, t, np.inf).astype(np.float32)
    normal[~hit] = 0.0
    cosi = np.where(hit, cosi, 0.0).astype(np.float32)
    return Hits(t, normal, albedo, label, surface, cosi)


# --- primitive meshes -------------------------------------------------------------------------


def rectangle(
    name: str,
    corner: npt.ArrayLike,
    edge_u: npt.ArrayLike,
    edge_v: npt.ArrayLike,
    label: int,
    *,
    albedo: float = 0.5,
    texture_uv: Callable[[Array, Array], Array] | None = None,
) -> Surface:
    """The parallelogram corner + s u + t v (s, t in 0..1); ``texture_uv`` takes metres along u and v."""
    c = np.asarray(corner, np.float64)
    u = np.asarray(edge_u, np.float64)
    v = np.asarray(edge_v, np.float64)
    vertices = np.stack([c, c + u, c + u + v, c + v])
    triangles = np.array([[0, 1, 2], [0, 2, 3]], np.int64)
    texture: Texture | None = None
    if texture_uv is not None:
        uu = u / float(np.dot(u, u))
        vv = v / float(np.dot(v, v))
        lu, lv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
        fn = texture_uv

        def texture(points: Array) -> Array:
            rel = points - c
            return fn(rel @ uu * lu, rel @ vv * lv)

    return Surface(name, vertices, triangles, label, albedo, texture)


def _yaw_matrix(yaw: float) -> Array:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _triangles(quads: Sequence[tuple[int, int, int, int]]) -> npt.NDArray[np.int64]:
    """Two triangles (a b c, a c d) per quad a b c d of vertex indices."""
    return np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int64)


def box(
    name: str,
    centre_xy: Sequence[float],
    size: Sequence[float],
    yaw: float,
    label: int,
    *,
    albedo: float,
    z0: float = 0.0,
) -> Surface:
    """A box standing on z0, ``size`` (x, y, z) in its own frame rotated by ``yaw`` about z."""
    sx, sy, sz = (float(s) for s in size)
    corners = np.array([[x, y, z] for z in (0.0, sz) for y in (-sy / 2, sy / 2) for x in (-sx / 2, sx / 2)], np.float64)
    vertices = corners @ _yaw_matrix(yaw).T + np.array([centre_xy[0], centre_xy[1], z0])
    # vertex index = 4 z + 2 y + x
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return Surface(name, vertices, _triangles(quads), label, albedo)


def cylinder(
    name: str,
    centre_xy: Sequence[float],
    radius: float,
    height: float,
    label: int,
    *,
    albedo: float,
    segments: int = 48,
) -> Surface:
    """A vertical cylinder from the ground to ``height`` with a top cap."""
    angles = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.stack([centre_xy[0] + radius * np.cos(angles), centre_xy[1] + radius * np.sin(angles)], axis=1)
    bottom = np.column_stack([ring, np.zeros(segments)])
    top = np.column_stack([ring, np.full(segments, height)])
    vertices = np.vstack([bottom, top, [[centre_xy[0], centre_xy[1], height]]])
    i = np.arange(segments)
    j = (i + 1) % segments
    side = np.concatenate([np.stack([i, j, j + segments], 1), np.stack([i, j + segments, i + segments], 1)])
    cap = np.stack([i + segments, j + segments, np.full(segments, 2 * segments)], 1)
    return Surface(name, vertices, np.concatenate([side, cap]).astype(np.int64), label, albedo)


def ground_with_holes(extent: Sequence[float], holes: Sequence[Sequence[float]], label: int, albedo: float) -> Surface:
    """The plane z = 0 over ``extent`` (x0, x1, y0, y1) minus axis-aligned rectangles (x0, x1, y0, y1)."""
    xs = sorted({float(extent[0]), float(extent[1]), *(float(h[k]) for h in holes for k in (0, 1))})
    ys = sorted({float(extent[2]), float(extent[3]), *(float(h[k]) for h in holes for k in (2, 3))})
    vertices: list[list[float]] = []
    triangles: list[list[int]] = []
    for a, b in itertools.pairwise(xs):
        for c, d in itertools.pairwise(ys):
            mx, my = (a + b) / 2, (c + d) / 2
            if any(h[0] < mx < h[1] and h[2] < my < h[3] for h in holes):
                continue
            n = len(vertices)
            vertices += [[a, c, 0.0], [b, c, 0.0], [b, d, 0.0], [a, d, 0.0]]
            triangles += [[n, n + 1, n + 2], [n, n + 2, n + 3]]
    return Surface("ground", np.array(vertices, np.float64), np.array(triangles, np.int64), label, albedo)


def hole_pit(name: str, rect: Sequence[float], depth: float, label: int, albedo: float) -> Surface:
    """Four walls and a floor below an axis-aligned opening (x0, x1, y0, y1) in the ground."""
    x0, x1, y0, y1 = (float(v) for v in rect)
    z = -float(depth)
    top = [[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]]
    low = [[x, y, z] for x, y, _ in top]
    vertices = np.array(top + low, np.float64)
    quads = [(4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return Surface(name, vertices, _triangles(quads), label, albedo)


def ramp(
    name: str,
    start_xy: Sequence[float],
    yaw: float,
    length: float,
    width: float,
    *,
    height: float,
    top_label: int,
    side_label: int,
    albedo: float,
) -> list[Surface]:
    """A wedge rising from the ground at ``start_xy`` along ``yaw`` to ``height`` over ``length``.

    Returns the sloped top (``top_label``) and the sides and high end (``side_label``) as two surfaces.
    """
    rot = _yaw_matrix(yaw)
    origin = np.array([start_xy[0], start_xy[1], 0.0])
    w = width / 2
    local = np.array(
        [[0, -w, 0], [length, -w, 0], [length, w, 0], [0, w, 0], [length, -w, height], [length, w, height]],
        np.float64,
    )
    vertices = local @ rot.T + origin
    top = Surface(f"{name} top", vertices, np.array([[0, 4, 5], [0, 5, 3]], np.int64), top_label, albedo)
    sides = np.array([[0, 1, 4], [3, 2, 5], [1, 2, 5], [1, 5, 4]], np.int64)
    return [top, Surface(f"{name} sides", vertices, sides, side_label, albedo)]


def sample_surface(surface: Surface, spacing: float) -> Array:
    """Points whose xy projection covers every triangle of a surface at most ``spacing`` apart (footprints).

    Vertical triangles project onto their edges, so only their edges are sampled.
    """
    out = []
    for tri in surface.triangles:
        a, b, c = surface.vertices[tri]
        for p, q in ((a, b), (b, c), (c, a)):
            n = max(1, int(np.ceil(np.linalg.norm(q - p) / spacing)))
            out.append(p + np.outer(np.linspace(0.0, 1.0, n + 1), q - p))
        normal = np.cross(b - a, c - a)
        if abs(normal[2]) <= 0.1 * np.linalg.norm(normal):
            continue
        n = max(1, int(np.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a)) / spacing)))
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        out.append(a + np.outer(i[keep] / n, b - a) + np.outer(j[keep] / n, c - a))
    return np.concatenate(out) if out else np.zeros((0, 3))
