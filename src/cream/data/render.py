"""Vectorised numpy ray caster and shader for the synthetic RGB-D world.

World frame: x, y horizontal, z up, floor at z = 0; the room spans [0, W] x [0, D] x [0, H]. Camera rays
are built with a camera-frame z component of 1, so the hit parameter t *is* the metric depth (no division
by the ray length). Everything is computed in float32 over all pixels of a batch of frames at once.
"""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass

import numpy as np

FLOOR, CEILING = 0, 1  # room surface ids; walls are 2 (x=0), 3 (x=W), 4 (y=0), 5 (y=D); shapes from 6
N_ROOM = 6
NOISE, CHECKER, TILES, STRIPES = 0, 1, 2, 3  # texture kinds
_EPS = 1e-4
_ROOM_NORMALS = np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], np.float32)
_ROOM_UV = ((0, 1), (0, 1), (1, 2), (1, 2), (0, 2), (0, 2))  # world axes spanning each room surface
_OTHER_AXES = np.array([[1, 2], [0, 2], [0, 1]])


@dataclass(frozen=True)
class Material:
    kind: int  # NOISE, CHECKER, TILES or STRIPES
    col_a: tuple[float, float, float]  # linear RGB in [0, 1]
    col_b: tuple[float, float, float]
    _: KW_ONLY  # the fields below take keywords
    scale: float  # pattern period in metres
    noise: float  # amplitude of the value-noise modulation
    salt: int  # decorrelates the noise of different surfaces


@dataclass(frozen=True)
class Shape:
    kind: str  # "box", "cylinder" or "sphere"
    center: tuple[float, float, float]  # box/cylinder: footprint centre and base z; sphere: its centre
    size: tuple[float, float, float]  # box: half x, half y, height; cylinder: r, r, height; sphere: r, r, r
    _: KW_ONLY  # the fields below take keywords
    yaw: float  # rotation about world z (boxes only)
    material: Material


@dataclass(frozen=True, kw_only=True)
class Scene:
    room: tuple[float, float, float]  # width (x), depth (y), height (z) in metres
    surfaces: tuple[Material, ...]  # the 6 room surfaces, indexed by surface id
    shapes: tuple[Shape, ...]
    sun_dir: tuple[float, float, float]  # unit vector towards the directional light
    ambient: float
    sun: float
    lamp_pos: tuple[float, float, float]
    lamp: float


# ----------------------------------------------------------------------------------------------- geometry
# Rays are tuples of per-axis arrays: numpy reductions over a trailing axis of length 3 are several times
# slower than elementwise arithmetic on separate components.
Vec = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass
class Rays:
    o: Vec  # origins, each (F,1)
    d: Vec  # directions with camera z = 1, each (F,P)
    inv: Vec  # 1 / d with zeros nudged, so slab divisions stay finite

    @classmethod
    def make(cls, o: Vec, d: Vec) -> Rays:
        return cls(o, d, tuple(1 / _safe(c) for c in d))


def _safe(d: np.ndarray) -> np.ndarray:
    return np.where(np.abs(d) < 1e-9, np.float32(1e-9), d)


def _to_local(v: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.float32(np.cos(yaw)), np.float32(np.sin(yaw))
    return np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1], v[..., 2]], axis=-1)


def hit_room(r: Rays, room: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Exit distance and surface id of rays starting inside the room."""
    t_best, face = None, None
    for axis, (o, d, inv, hi) in enumerate(zip(r.o, r.d, r.inv, room, strict=True)):
        positive = d > 0
        t = (np.where(positive, np.float32(hi), np.float32(0)) - o) * inv
        f = np.where(positive, CEILING, FLOOR) if axis == 2 else 2 + 2 * axis + positive
        if t_best is None:
            t_best, face = t, f
        else:
            closer = t < t_best
            t_best, face = np.where(closer, t, t_best), np.where(closer, f, face)
    return t_best, face


def _slab(o: np.ndarray, inv: np.ndarray, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    t1, t2 = (lo - o) * inv, (hi - o) * inv
    return np.minimum(t1, t2), np.maximum(t1, t2)


def _hit_box(s: Shape, r: Rays) -> np.ndarray:
    cx, cy, z0 = s.center
    hx, hy, h = s.size
    c, sn = np.float32(np.cos(s.yaw)), np.float32(np.sin(s.yaw))
    ox, oy = r.o[0] - cx, r.o[1] - cy
    dx, dy = r.d[0], r.d[1]
    n0, f0 = _slab(c * ox + sn * oy, 1 / _safe(c * dx + sn * dy), -hx, hx)
    n1, f1 = _slab(c * oy - sn * ox, 1 / _safe(c * dy - sn * dx), -hy, hy)
    n2, f2 = _slab(r.o[2], r.inv[2], z0, z0 + h)
    t_near = np.maximum(np.maximum(n0, n1), n2)
    t_far = np.minimum(np.minimum(f0, f1), f2)
    return np.where((t_near <= t_far) & (t_near > _EPS), t_near, np.inf)


def _hit_cylinder(s: Shape, r: Rays) -> np.ndarray:
    cx, cy, z0 = s.center
    rad, _, h = s.size
    ox, oy, oz = r.o[0] - cx, r.o[1] - cy, r.o[2]
    dx, dy, dz = r.d
    a = dx * dx + dy * dy + 1e-12
    b = ox * dx + oy * dy
    disc = b * b - a * (ox * ox + oy * oy - rad * rad)
    t_side = (-b - np.sqrt(np.maximum(disc, 0))) / a
    z = oz + t_side * dz
    t = np.where((disc >= 0) & (t_side > _EPS) & (z >= z0) & (z <= z0 + h), t_side, np.inf)
    for zc in (z0, z0 + h):  # caps, needed when the camera is above (or below) the cylinder
        tc = (zc - oz) * r.inv[2]
        inside = (ox + tc * dx) ** 2 + (oy + tc * dy) ** 2 <= rad * rad
        t = np.where(inside & (tc > _EPS) & (tc < t), tc, t)
    return t


def _hit_sphere(s: Shape, r: Rays) -> np.ndarray:
    ox, oy, oz = (o - c for o, c in zip(r.o, s.center, strict=True))
    dx, dy, dz = r.d
    a = dx * dx + dy * dy + dz * dz
    b = ox * dx + oy * dy + oz * dz
    disc = b * b - a * (ox * ox + oy * oy + oz * oz - s.size[0] ** 2)
    t = (-b - np.sqrt(np.maximum(disc, 0))) / a
    return np.where((disc >= 0) & (t > _EPS), t, np.inf)


_HIT = {"box": _hit_box, "cylinder": _hit_cylinder, "sphere": _hit_sphere}


def cast(scene: Scene, r: Rays) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit distance (the depth, as camera z = 1) and surface id per ray."""
    t, sid = hit_room(r, scene.room)
    for k, shape in enumerate(scene.shapes):
        tk = _HIT[shape.kind](shape, r)
        closer = tk < t
        t = np.where(closer, tk, t)
        sid = np.where(closer, N_ROOM + k, sid)
    return t, sid


# ------------------------------------------------------------------------------------- surface geometry
def _surface_box(s: Shape, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cx, cy, z0 = s.center
    hx, hy, h = s.size
    q = _to_local(p - np.array([cx, cy, z0 + h / 2], np.float32), s.yaw)
    gap = np.abs(np.abs(q) - np.array([hx, hy, h / 2], np.float32))
    axis = np.argmin(gap, axis=-1)
    n_local = np.zeros_like(q)
    np.put_along_axis(n_local, axis[:, None], np.sign(np.take_along_axis(q, axis[:, None], 1)), 1)
    uv = np.take_along_axis(q, _OTHER_AXES[axis], axis=1)
    return _to_local(n_local, -s.yaw), uv


def _surface_cylinder(s: Shape, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cx, cy, z0 = s.center
    r, _, h = s.size
    x, y, z = p[:, 0] - cx, p[:, 1] - cy, p[:, 2]
    rho = np.sqrt(x * x + y * y) + 1e-9
    cap_gap = np.minimum(np.abs(z - z0), np.abs(z - z0 - h))
    on_cap = cap_gap < np.abs(rho - r)
    cap_sign = np.where(z > z0 + h / 2, 1.0, -1.0).astype(np.float32)
    zero = np.zeros_like(x)
    n = np.where(
        on_cap[:, None], np.stack([zero, zero, cap_sign], -1), np.stack([x / rho, y / rho, zero], -1)
    )
    side_uv = np.stack([np.arctan2(y, x) * r, z], -1)
    return n, np.where(on_cap[:, None], np.stack([x, y], -1), side_uv)


def _surface_sphere(s: Shape, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = (p - np.asarray(s.center, np.float32)) / s.size[0]
    return n, np.stack([np.arctan2(n[:, 1], n[:, 0]) * s.size[0], p[:, 2]], -1)


_SURFACE = {"box": _surface_box, "cylinder": _surface_cylinder, "sphere": _surface_sphere}


# ------------------------------------------------------------------------------------------- textures
def _hash01(a: np.ndarray, b: np.ndarray, salt: int) -> np.ndarray:
    """Integer lattice hash to [0, 1]; cheap and stateless, so textures need no stored tables."""
    x = (a * 374761393 + b * 668265263 + salt * 1442695041) & 0xFFFFFFFF
    x = ((x ^ (x >> 13)) * 1274126177) & 0xFFFFFFFF
    return ((x ^ (x >> 16)) & 0xFFFF).astype(np.float32) / np.float32(65535)


def value_noise(u: np.ndarray, v: np.ndarray, salt: int) -> np.ndarray:
    iu, iv = np.floor(u), np.floor(v)
    fu, fv = u - iu, v - iv
    fu, fv = fu * fu * (3 - 2 * fu), fv * fv * (3 - 2 * fv)
    iu, iv = iu.astype(np.int64), iv.astype(np.int64)
    top = _hash01(iu, iv, salt) * (1 - fu) + _hash01(iu + 1, iv, salt) * fu
    bottom = _hash01(iu, iv + 1, salt) * (1 - fu) + _hash01(iu + 1, iv + 1, salt) * fu
    return top * (1 - fv) + bottom * fv


def albedo(m: Material, uv: np.ndarray) -> np.ndarray:
    u, v = uv[:, 0] / m.scale, uv[:, 1] / m.scale
    a, b = np.asarray(m.col_a, np.float32), np.asarray(m.col_b, np.float32)
    n = 0.65 * value_noise(4 * u, 4 * v, m.salt) + 0.35 * value_noise(11 * u, 11 * v, m.salt + 1)
    if m.kind == NOISE:
        return a + (b - a) * n[:, None]
    if m.kind == CHECKER:
        mix = ((np.floor(u) + np.floor(v)) % 2)[:, None]
    elif m.kind == TILES:  # per-tile brightness jitter, dark grout lines
        iu, iv = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        jitter = 0.8 + 0.4 * _hash01(iu, iv, m.salt + 2)
        grout = (u - np.floor(u) < 0.05) | (v - np.floor(v) < 0.05)
        return np.where(grout[:, None], b, a * jitter[:, None] * (1 + m.noise * (n[:, None] - 0.5)))
    else:  # STRIPES along u
        mix = (0.5 + 0.5 * np.sin(2 * np.pi * u))[:, None]
    return (a + (b - a) * mix) * (1 + m.noise * (n[:, None] - 0.5))


# -------------------------------------------------------------------------------------------- shading
def _floor_occlusion(scene: Scene, p: np.ndarray) -> np.ndarray:
    """Soft contact shadows under objects standing on the floor: a cheap, strong depth cue."""
    occ = np.ones(len(p), np.float32)
    for s in scene.shapes:
        if s.kind == "sphere":
            if s.center[2] - s.size[0] > 0.01:
                continue
            gap = np.hypot(p[:, 0] - s.center[0], p[:, 1] - s.center[1]) - 0.3 * s.size[0]
            reach = 0.5 * s.size[0]
        elif s.center[2] > 0.01:
            continue
        elif s.kind == "cylinder":
            gap = np.hypot(p[:, 0] - s.center[0], p[:, 1] - s.center[1]) - s.size[0]
            reach = 0.12
        else:
            q = _to_local(p - np.array([s.center[0], s.center[1], 0], np.float32), s.yaw)[:, :2]
            gap = np.linalg.norm(np.maximum(np.abs(q) - np.array(s.size[:2], np.float32), 0), axis=-1)
            reach = 0.12
        occ *= 1 - 0.55 * np.exp(-np.maximum(gap, 0) / reach)
    return occ


def _surface_albedo(scene: Scene, s: int, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normals and albedo of the points p (M,3) that all lie on surface s."""
    if s < N_ROOM:
        return np.broadcast_to(_ROOM_NORMALS[s], p.shape), albedo(scene.surfaces[s], p[:, list(_ROOM_UV[s])])
    shape = scene.shapes[s - N_ROOM]
    n, uv = _SURFACE[shape.kind](shape, p)
    return n, albedo(shape.material, uv)


def shade(scene: Scene, p: np.ndarray, sid: np.ndarray) -> np.ndarray:
    """Linear RGB for hit points p (M,3) with surface ids sid (M,)."""
    # Sort once by surface so each surface is a contiguous slice (cheaper than one mask per surface).
    order = np.argsort(sid, kind="stable")
    p, sid = p[order], sid[order]
    bounds = np.flatnonzero(np.diff(sid)) + 1
    starts, ends = np.r_[0, bounds], np.r_[bounds, len(sid)]
    rgb, normal = np.empty_like(p), np.empty_like(p)
    for i0, i1 in zip(starts, ends, strict=True):
        normal[i0:i1], rgb[i0:i1] = _surface_albedo(scene, int(sid[i0]), p[i0:i1])
    to_lamp = np.asarray(scene.lamp_pos, np.float32) - p
    lx, ly, lz = to_lamp[:, 0], to_lamp[:, 1], to_lamp[:, 2]
    nx, ny, nz = normal[:, 0], normal[:, 1], normal[:, 2]
    dist2 = lx * lx + ly * ly + lz * lz
    lamp = scene.lamp * np.maximum(nx * lx + ny * ly + nz * lz, 0) / np.sqrt(dist2) / (1 + 0.3 * dist2)
    sx, sy, sz = scene.sun_dir
    light = scene.ambient + scene.sun * np.maximum(nx * sx + ny * sy + nz * sz, 0) + lamp
    if len(sid) and sid[0] == FLOOR:  # FLOOR is id 0, so floor points are the first slice
        light[: ends[0]] *= _floor_occlusion(scene, p[: ends[0]])
    out = np.empty_like(rgb)
    out[order] = rgb * light[:, None]
    return out


# ------------------------------------------------------------------------------------------ rendering
def camera_rays(K: np.ndarray, height: int, width: int) -> np.ndarray:
    """Camera-frame ray directions (H*W, 3) with z = 1 through pixel centres (u, v integer)."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    x = (u - K[0, 2]) / K[0, 0]
    y = (v - K[1, 2]) / K[1, 1]
    return np.stack([x, y, np.ones_like(x)], -1).reshape(-1, 3)


# Display gamma via a lookup table (a float pow per channel is slow), so dark corners keep some texture.
_GAMMA_LUT = np.round(255 * np.linspace(0, 1, 4096) ** (1 / 2.2)).astype(np.uint8)


def render_frames(
    scene: Scene, K: np.ndarray, poses: np.ndarray, height: int, width: int, chunk_rays: int = 160_000
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Render rgb uint8 (N,H,W,3), depth float32 (N,H,W; 0 = no hit) and surface ids int16 (N,H,W)."""
    rays = camera_rays(K, height, width)
    n = len(poses)
    rgb = np.zeros((n, height * width, 3), np.uint8)
    depth = np.zeros((n, height * width), np.float32)
    sid = np.full((n, height * width), -1, np.int16)
    step = max(1, chunk_rays // len(rays))  # frames per batch: big enough to amortise numpy overhead
    for f0 in range(0, n, step):
        pose = poses[f0 : f0 + step].astype(np.float32)
        o = tuple(pose[:, i, 3:4] for i in range(3))
        # world direction = R @ (x, y, 1): the third camera column is added, not multiplied
        d = tuple(
            pose[:, i, 0:1] * rays[:, 0] + pose[:, i, 1:2] * rays[:, 1] + pose[:, i, 2:3] for i in range(3)
        )
        t, s = cast(scene, Rays.make(o, d))
        hit = np.isfinite(t)
        p = np.stack([oc + t * dc for oc, dc in zip(o, d, strict=True)], -1)[hit]
        lin = shade(scene, p, s[hit])
        block = np.zeros(t.shape + (3,), np.uint8)
        block[hit] = _GAMMA_LUT[(np.clip(lin, 0, 1) * (len(_GAMMA_LUT) - 1) + 0.5).astype(np.int32)]
        rgb[f0 : f0 + step] = block
        depth[f0 : f0 + step] = np.where(hit, t, 0)
        sid[f0 : f0 + step] = np.where(hit, s, -1)
    shape = (n, height, width)
    return rgb.reshape(shape + (3,)), depth.reshape(shape), sid.reshape(shape)
