#!/usr/bin/env python3
"""Author fresco's USD test shots (fixtures/shots/*.usda) and bad inputs (fixtures/bad/).

    .venv/bin/python tools/make_fixtures.py

Needs usd-core and numpy; run tools/make_envmaps.py for the textures the shots
reference (relative asset paths ../envmaps/*.exr and ../textures/checker.png).
Output is deterministic: the same script writes the same bytes. Meshes are
generated with numpy and rounded to 6 decimals.

Conventions of every shot
-------------------------
upAxis "Y", metersPerUnit 1, /World (Xform) is the default prim, the camera is
/World/Camera (perspective, focalLength 35, apertures 36 x 20.25, clipping
(0.1, 1000), placed with xformOp:translate + xformOp:rotateXYZ = (pitch, yaw, 0):
it looks along (-cos(pitch) sin(yaw), sin(pitch), -cos(pitch) cos(yaw))), the
dome is /World/Dome (intensity 1, exposure 0, colour (1,1,1), latlong texture
relative to the layer), materials are UsdPreviewSurface under /World/Looks.
Unless stated otherwise: timeCodesPerSecond = framesPerSecond = 24, frames
1..24, and every animated op has a time sample at every integer frame with
values linear in the time code t (so USD's linear interpolation is exact).
Op order is always translate, then rotate: a prim's local matrix is
R(angle) followed by the translation (row vectors: M = R * T).

Analytic motion (t = time code, s = seconds = t / timeCodesPerSecond)
--------------------------------------------------------------------
helico.usda (24 tc/s): /World/Helico/Rotor translate (0, 2.05, 0),
    rotateY = 7.5 * (t - 1) deg   -> angular velocity (0, pi, 0) rad/s (180 deg/s)
    Blade0..3 and Hub are static children (Blade i: rotateY = 90 * i deg).
    Dome rotateY = 120 deg (static).
killeroo.usda (24 tc/s): /World/Knot translate (-1.3, 1.4, 0), rotateY = 5 * (t - 1) deg
    -> (0, 120 deg/s = 2*pi/3 rad/s, 0); /World/Blob translate (1.3, 1.35, 0),
    rotateY = -4 * (t - 1) deg -> (0, -96 deg/s, 0).
car.usda (24 tc/s): only the camera moves: orbit angle a(t) = 20 + 90 * (t - 1) / 23 deg,
    eye = (7 sin a, 2.5, 7 cos a), looking at (0, 0.7, 0) (90 degrees from frame 1 to 24,
    3.913 deg per frame = 93.91 deg/s about +Y; translate is sampled on the circle, so
    between frames USD interpolates along the chord).
static.usda: no time samples anywhere.
nested.usda (24 tc/s):
    /World/Spinner          rotateY = 3.75 * (t - 1) deg  -> angular velocity (0, pi/2, 0) rad/s
    /World/Spinner/ArmA     translate = (1 + 0.05 * (t - 1), 0.5, 0)
                            -> velocity in the Spinner's space (1.2, 0, 0) units/s
    /World/Spinner/ArmB     translate = (-1.5, 0.5 + 0.02 * (t - 1), 0)
                            -> velocity in the Spinner's space (0, 0.48, 0) units/s
    ArmA/Cube, ArmB/Cube    static 0.4 m cubes centred on their arm's origin.
    The Spinner's pivot is the world origin, so a point with position p(t) in ArmA's
    space has world position Ry(theta(t)) (p + a(t)) and world velocity
    omega x x_world + Ry(theta) (1.2, 0, 0), omega = (0, pi/2, 0) rad/s.
keyed.usda (24 tc/s): motion at the ends of an animation.
    /World/Hub (a box) translate (0, 1, 0), rotateY = 20 * (t - 1) deg -> (0, 8 pi / 3 rad/s
    = 8.378, 0) up to its last key at frame 24, held after; static children
    /World/Hub/ArmA translate (1.5, 0, 0) and /World/Hub/ArmB translate (-1.5, 0.3, 0),
    rotateXYZ (30, 0, 0) deg. /World/Late translate (0, 0.5, -2) has two keys, rotateY 0 at frame 6 and
    180 deg at frame 18 (2 pi rad/s between them, held before and after); static child
    /World/Late/Tip translate (0.8, 0, 0).
deform.usda (24 tc/s): /World/Flag (translate (0, 0.8, 0), static) is a 2 m x 1 m sheet
    in its local XZ plane, 20 x 10 quads (21 x 11 points, x in [-1, 1], z in [-0.5, 0.5])
    whose points are time-sampled at every frame:
        y(x, t) = 0.1 * sin(2*pi * (x / 2 - t / 24))           (x = local x in metres)
    and whose `velocities` (units per SECOND) are the analytic derivative:
        v(x, t) = (0, -0.2 * pi * cos(2*pi * (x / 2 - t / 24)), 0)
    (d/dt per time code is -(0.2*pi/24) cos(...); times 24 tc/s). The wave travels
    along +x at 2 m/s. The mesh also has the frame-1 points as its default value.
motion.usda (48 tc/s, 24 fps, frames 1..48):
    /World/Cube  unit cube, translate = (0.25 * (t - 1), 0.5, 0)  -> (12, 0, 0) units/s
    /World/Rotor translate (3, 1.5, -3), rotateY = 2.5 * (t - 1) deg
                 -> 120 deg/s = (0, 2*pi/3, 0) rad/s
sweep.usda (24 tc/s): /World/Bar (a 2.4 x 0.08 x 0.08 m bar) translate (0, 1, 0),
    rotateY = 2.5 * (t - 1) deg -> (0, 60 deg/s = pi/3 rad/s, 0): it spins in place, so
    its origin does not move (the paper's linear motion model sees no motion at all).
    Its lamp60 shadow sweeps the Lambert ground; the bar is thin, so from the ground it
    covers little of the hemisphere (the occlusion-ratio test cannot see its shadow
    move) while it blocks the lamp fully: only the temporal bandwidth expires the
    points its shadow leaves.
sweep_sky.usda: sweep.usda under the constant (1, 1, 1) dome: the bar's soft
    shadow moves over a light of bandwidth 0, which eq. 18's |v_dot| B_L alone
    reads as no change at all.
constant_env.usda: static Lambert ground (albedo 0.5) and sphere (albedo 0.8, r = 1,
    centre (0, 1, 0)) under the constant (1, 1, 1) dome.

Bad inputs (fixtures/bad/, hand-written text, each a valid minimal shot except
for the defect its name says): syntax_error, nan_matrix, nan_point,
missing_texture, no_camera, unknown_binding, face_index_out_of_range,
start_after_end, start_nan, huge_range (endTimeCode 1e12), roughness_color
(authored as color3f), diffuse_float (diffuseColor as float), intensity_string
(dome intensity as a string), metallic_2, roughness_negative.
"""

import math
import os
import sys

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHOT_DIR = os.path.join(ROOT, "fixtures", "shots")
BAD_DIR = os.path.join(ROOT, "fixtures", "bad")

SKY_LAMPS = "../envmaps/sky_lamps.exr"
SKY_SOFT = "../envmaps/sky_soft.exr"
CONSTANT = "../envmaps/constant.exr"
CHECKER = "../textures/checker.png"

# dome-local lamp directions of sky_lamps.exr (see make_envmaps.py): (name, elevation, azimuth)
LAMPS = [("lamp60", 60.0, 30.0), ("lamp35", 35.0, 150.0), ("lamp20", 20.0, 260.0)]


def r6(a):
    """Round to 6 decimals; + 0.0 turns -0.0 into 0.0 so the text never says -0."""
    return np.round(np.asarray(a, dtype=np.float64), 6) + 0.0


def rf(x):
    return float(r6(x))


# ---------------------------------------------------------------------------
# Mesh generation (numpy). A mesh is a dict: points (N,3), counts (F,), indices,
# optional normals (N,3, vertex interpolation), optional st + st_interp.


def mesh(points, faces, normals=None, st=None, st_interp=None):
    counts = np.array([len(f) for f in faces], dtype=np.int32)
    indices = np.array([i for f in faces for i in f], dtype=np.int32)
    return {"points": np.asarray(points, dtype=np.float64), "counts": counts,
            "indices": indices, "normals": normals, "st": st, "st_interp": st_interp}


def fan_triangles(m):
    tris = []
    base = 0
    for c in m["counts"]:
        f = m["indices"][base:base + c]
        for k in range(1, c - 1):
            tris.append((f[0], f[k], f[k + 1]))
        base += c
    return np.array(tris, dtype=np.int64)


def triangle_count(m):
    return int(np.sum(m["counts"] - 2))


def face_normals(points, tris):
    a, b, c = points[tris[:, 0]], points[tris[:, 1]], points[tris[:, 2]]
    return np.cross(b - a, c - a)


def vertex_normals(points, faces):
    m = mesh(points, faces)
    tris = fan_triangles(m)
    fn = face_normals(m["points"], tris)
    acc = np.zeros_like(m["points"])
    for k in range(3):
        np.add.at(acc, tris[:, k], fn)
    return acc / np.linalg.norm(acc, axis=1, keepdims=True)


def check_orientation(name, m, closed):
    """Faces must be counter-clockwise seen from outside (rightHanded)."""
    tris = fan_triangles(m)
    p = m["points"]
    fn = face_normals(p, tris)
    if m["normals"] is not None:
        n = m["normals"]
        agree = np.einsum("ij,ij->i", fn, n[tris[:, 0]] + n[tris[:, 1]] + n[tris[:, 2]])
        bad = int(np.count_nonzero(agree <= 0))
        if bad:
            raise AssertionError(f"{name}: {bad} triangles disagree with their normals")
    if closed:
        a, b, c = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
        vol = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
        if vol <= 0:
            raise AssertionError(f"{name}: closed mesh has non-positive volume {vol}")


def box(hx, hy, hz, center=(0.0, 0.0, 0.0)):
    """Axis-aligned box, 8 shared points, 6 outward quads, no normals (flat)."""
    cx, cy, cz = center
    pts = [(cx + sx * hx, cy + sy * hy, cz + sz * hz)
           for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    # index = 4*ix + 2*iy + iz
    faces = [(0, 1, 3, 2), (4, 6, 7, 5),   # -X, +X
             (0, 4, 5, 1), (2, 3, 7, 6),   # -Y, +Y
             (0, 2, 6, 4), (1, 5, 7, 3)]   # -Z, +Z
    return mesh(pts, faces)


def box_face_varying_st(hx, hy, hz):
    """Box with 6 quads and faceVarying st (each face shows the whole texture)."""
    m = box(hx, hy, hz)
    corner_st = [(0, 0), (1, 0), (1, 1), (0, 1)]
    m["st"] = np.array(corner_st * 6, dtype=np.float64)
    m["st_interp"] = UsdGeom.Tokens.faceVarying
    return m


def grid_xz(x0, x1, z0, z1, nx, nz, y=0.0, st_scale=None, triangles=None):
    """Plane facing +Y, nx x nz cells. triangles(cx, cz) -> True splits that cell in two.
    st = ((x - x0) / (x1 - x0), (z1 - z) / (z1 - z0)) * st_scale, vertex interpolation.
    Returns the mesh and, per face, the centre x of its cell."""
    xs = np.linspace(x0, x1, nx + 1)
    zs = np.linspace(z0, z1, nz + 1)
    pts = [(x, y, z) for z in zs for x in xs]

    def vid(i, j):
        return j * (nx + 1) + i

    faces, centres = [], []
    for j in range(nz):
        for i in range(nx):
            a, b, c, d = vid(i, j), vid(i, j + 1), vid(i + 1, j + 1), vid(i + 1, j)
            cx = 0.5 * (xs[i] + xs[i + 1])
            cz = 0.5 * (zs[j] + zs[j + 1])
            if triangles is not None and triangles(cx, cz):
                faces += [(a, b, c), (a, c, d)]
                centres += [cx, cx]
            else:
                faces.append((a, b, c, d))
                centres.append(cx)
    m = mesh(pts, faces)
    if st_scale is not None:
        p = m["points"]
        s = (p[:, 0] - x0) / (x1 - x0) * st_scale
        t = (z1 - p[:, 2]) / (z1 - z0) * st_scale
        m["st"] = np.stack([s, t], axis=1)
        m["st_interp"] = UsdGeom.Tokens.vertex
    return m, np.array(centres)


def rounded_box(h, r, k=4, density=3.0):
    """Box of half extents h with edges and corners rounded by radius r, made of quads
    on a cube grid (shared points), with analytic smooth normals.
    Per axis: k cells on each rounded strip, ~density cells per unit on the flat part."""
    h = np.asarray(h, dtype=np.float64)
    coords = []
    for a in range(3):
        flat = h[a] - r
        m_flat = max(1, int(round(2.0 * flat * density)))
        c = np.concatenate([np.linspace(-h[a], -flat, k + 1),
                            np.linspace(-flat, flat, m_flat + 1)[1:-1],
                            np.linspace(flat, h[a], k + 1)])
        coords.append(c)
    dims = [len(c) - 1 for c in coords]
    index = {}
    pts = []

    def vid(ijk):
        if ijk not in index:
            index[ijk] = len(pts)
            pts.append(ijk)
        return index[ijk]

    faces = []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3  # (a, b, c) is a right-handed cyclic order
        for side in (0, dims[a]):
            outward = 1 if side else -1
            for i in range(dims[b]):
                for j in range(dims[c]):
                    corners = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        ijk = [0, 0, 0]
                        ijk[a], ijk[b], ijk[c] = side, i + di, j + dj
                        corners.append(vid(tuple(ijk)))
                    # e_b x e_c = e_a: this order faces +a
                    faces.append(tuple(corners) if outward > 0 else tuple(corners[::-1]))
    grid = np.array(pts)
    P = np.stack([coords[a][grid[:, a]] for a in range(3)], axis=1)
    inner = h - r
    q = np.clip(P, -inner, inner)
    n = P - q
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return mesh(q + r * n, faces, normals=n)


def uv_sphere(radius, nlon, nlat, radial=None):
    """Sphere with triangle fans at the poles and quads elsewhere, shared seam.
    radial(theta, phi) -> radius multiplier (must be smooth on the sphere); with it the
    normals are computed from the mesh, without it they are analytic."""
    verts = [(0.0, np.pi, 0.0)]  # (theta, phi) pairs; north pole first
    for i in range(1, nlat):
        for j in range(nlon):
            verts.append((np.pi * i / nlat, 2.0 * np.pi * j / nlon, 0.0))
    verts.append((np.pi, 0.0, 0.0))
    tp = np.array(verts)
    theta, phi = tp[:, 0], tp[:, 1]
    d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], axis=1)
    d[0] = (0.0, 1.0, 0.0)
    d[-1] = (0.0, -1.0, 0.0)
    rad = radius * (radial(theta, phi) if radial is not None else np.ones_like(theta))
    pts = d * rad[:, None]
    south = len(verts) - 1

    def ring(i, j):  # i = 1..nlat-1
        return 1 + (i - 1) * nlon + (j % nlon)

    faces = []
    for j in range(nlon):  # north cap, CCW seen from outside (phi grows towards +X from +Z)
        faces.append((0, ring(1, j), ring(1, j + 1)))
    for i in range(1, nlat - 1):
        for j in range(nlon):
            faces.append((ring(i, j), ring(i + 1, j), ring(i + 1, j + 1), ring(i, j + 1)))
    for j in range(nlon):
        faces.append((south, ring(nlat - 1, j + 1), ring(nlat - 1, j)))
    normals = d if radial is None else vertex_normals(pts, faces)
    return mesh(pts, faces, normals=normals)


def cylinder(radius, length, n=32, axis="y"):
    """Closed cylinder centred on the origin: smooth side quads, flat triangle-fan caps
    (cap rims are separate points so the vertex normals can be flat there)."""
    ang = 2.0 * np.pi * np.arange(n) / n
    cs, sn = np.cos(ang), np.sin(ang)
    hl = 0.5 * length
    pts, nrm, faces = [], [], []
    # side: ring at -hl (0..n-1), ring at +hl (n..2n-1)
    for y in (-hl, hl):
        for k in range(n):
            pts.append((radius * sn[k], y, radius * cs[k]))
            nrm.append((sn[k], 0.0, cs[k]))
    for k in range(n):
        k1 = (k + 1) % n
        faces.append((k, k1, n + k1, n + k))
    # caps
    for y, ny in ((hl, 1.0), (-hl, -1.0)):
        base = len(pts)
        pts.append((0.0, y, 0.0))
        nrm.append((0.0, ny, 0.0))
        for k in range(n):
            pts.append((radius * sn[k], y, radius * cs[k]))
            nrm.append((0.0, ny, 0.0))
        for k in range(n):
            a, b = base + 1 + k, base + 1 + (k + 1) % n
            faces.append((base, a, b) if ny > 0 else (base, b, a))
    pts, nrm = np.array(pts), np.array(nrm)
    if axis == "x":  # rotate -90 deg about Z: +Y -> +X
        rot = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], dtype=np.float64).T
    elif axis == "z":  # rotate +90 deg about X: +Y -> +Z
        rot = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=np.float64)
    else:
        rot = np.eye(3)
    if axis != "y":
        pts, nrm = pts @ rot.T, nrm @ rot.T
    return mesh(pts, faces, normals=nrm)


def torus_knot(p=2, q=3, R=0.55, r=0.22, tube=0.12, nu=256, nv=16):
    """(p, q) torus knot tube, core circle in the XY plane, quads, analytic normals."""
    t = 2.0 * np.pi * np.arange(nu) / nu
    rc = R + r * np.cos(q * t)
    c = np.stack([rc * np.cos(p * t), rc * np.sin(p * t), r * np.sin(q * t)], axis=1)
    dc = np.stack([-r * q * np.sin(q * t) * np.cos(p * t) - rc * p * np.sin(p * t),
                   -r * q * np.sin(q * t) * np.sin(p * t) + rc * p * np.cos(p * t),
                   r * q * np.cos(q * t)], axis=1)
    T = dc / np.linalg.norm(dc, axis=1, keepdims=True)
    v = c - np.stack([R * np.cos(p * t), R * np.sin(p * t), np.zeros_like(t)], axis=1)
    N = v - np.einsum("ij,ij->i", v, T)[:, None] * T
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    B = np.cross(T, N)
    s = 2.0 * np.pi * np.arange(nv) / nv
    nrm = (np.cos(s)[None, :, None] * N[:, None, :] + np.sin(s)[None, :, None] * B[:, None, :])
    pts = c[:, None, :] + tube * nrm
    faces = []
    for i in range(nu):
        for j in range(nv):
            a = i * nv + j
            b = i * nv + (j + 1) % nv
            cc = ((i + 1) % nu) * nv + (j + 1) % nv
            d = ((i + 1) % nu) * nv + j
            faces.append((a, b, cc, d))
    return mesh(pts.reshape(-1, 3), faces, normals=nrm.reshape(-1, 3))


def star_blob_radial(theta, phi):
    # sin^5(theta) cos(5 phi) and cos(4 theta) are polynomials in the unit direction,
    # so the surface is smooth at the poles too
    return 1.0 + 0.22 * np.sin(theta) ** 5 * np.cos(5.0 * phi) + 0.12 * np.cos(4.0 * theta)


# ---------------------------------------------------------------------------
# USD authoring helpers


def new_stage(start=1, end=24, tcps=24.0, fps=24.0):
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(end)
    stage.SetTimeCodesPerSecond(tcps)
    stage.SetFramesPerSecond(fps)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    UsdGeom.Scope.Define(stage, "/World/Looks")
    return stage


def frames(stage):
    return range(int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode()) + 1)


def set_op(op, value):
    """value: a constant, or a dict time -> value (time samples)."""
    if isinstance(value, dict):
        for t in sorted(value):
            op.Set(value[t], Usd.TimeCode(t))
    else:
        op.Set(value)


def place(xformable, translate=None, rotate_y=None, rotate_xyz=None):
    if translate is not None:
        if isinstance(translate, dict):
            translate = {t: Gf.Vec3d(*map(rf, v)) for t, v in translate.items()}
        else:
            translate = Gf.Vec3d(*map(rf, translate))
        set_op(xformable.AddTranslateOp(), translate)
    if rotate_y is not None:
        if isinstance(rotate_y, dict):
            rotate_y = {t: rf(v) for t, v in rotate_y.items()}
        else:
            rotate_y = rf(rotate_y)
        set_op(xformable.AddRotateYOp(), rotate_y)
    if rotate_xyz is not None:
        if isinstance(rotate_xyz, dict):
            rotate_xyz = {t: Gf.Vec3f(*map(rf, v)) for t, v in rotate_xyz.items()}
        else:
            rotate_xyz = Gf.Vec3f(*map(rf, rotate_xyz))
        set_op(xformable.AddRotateXYZOp(), rotate_xyz)


def look_at_angles(eye, target):
    """(pitch, yaw) in degrees for rotateXYZ = (pitch, yaw, 0) so -Z looks at target."""
    f = np.asarray(target, dtype=np.float64) - np.asarray(eye, dtype=np.float64)
    f /= np.linalg.norm(f)
    pitch = math.degrees(math.asin(f[1]))
    yaw = math.degrees(math.atan2(-f[0], -f[2]))
    return pitch, yaw


def add_camera(stage, eye, target):
    """eye/target: tuples, or dicts time -> tuple (an animated camera)."""
    cam = UsdGeom.Camera.Define(stage, "/World/Camera")
    cam.CreateProjectionAttr(UsdGeom.Tokens.perspective)
    cam.CreateFocalLengthAttr(35.0)
    cam.CreateHorizontalApertureAttr(36.0)
    cam.CreateVerticalApertureAttr(20.25)
    cam.CreateClippingRangeAttr(Gf.Vec2f(0.1, 1000.0))
    if isinstance(eye, dict):
        rot, prev_yaw = {}, None
        for t in sorted(eye):
            pitch, yaw = look_at_angles(eye[t], target[t] if isinstance(target, dict) else target)
            if prev_yaw is not None:  # unwrap so interpolation never spins the long way
                yaw += 360.0 * round((prev_yaw - yaw) / 360.0)
            prev_yaw = yaw
            rot[t] = (pitch, yaw, 0.0)
        place(cam, translate=eye, rotate_xyz=rot)
    else:
        pitch, yaw = look_at_angles(eye, target)
        place(cam, translate=eye, rotate_xyz=(pitch, yaw, 0.0))
    return cam


def add_dome(stage, texture, rotate_y=None):
    dome = UsdLux.DomeLight.Define(stage, "/World/Dome")
    dome.CreateTextureFileAttr(Sdf.AssetPath(texture))
    dome.CreateTextureFormatAttr(UsdLux.Tokens.latlong)
    dome.CreateIntensityAttr(1.0)
    dome.CreateExposureAttr(0.0)
    dome.CreateColorAttr(Gf.Vec3f(1.0, 1.0, 1.0))
    if rotate_y is not None:
        place(dome, rotate_y=rotate_y)
    return dome


def add_material(stage, name, color=(0.5, 0.5, 0.5), roughness=0.5, metallic=0.0, texture=None):
    """UsdPreviewSurface, metallic workflow. Lambert: metallic 0; metals: metallic 1
    (roughness 0 = mirror), their specularColor mirrors diffuseColor (unused by
    the metallic workflow, written for readers that look at it)."""
    path = f"/World/Looks/{name}"
    mat = UsdShade.Material.Define(stage, path)
    sh = UsdShade.Shader.Define(stage, path + "/PreviewSurface")
    sh.CreateIdAttr("UsdPreviewSurface")
    diffuse = sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    if texture is None:
        diffuse.Set(Gf.Vec3f(*map(rf, color)))
    sh.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(rf(roughness))
    sh.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(rf(metallic))
    spec = color if metallic >= 0.5 else (0.0, 0.0, 0.0)
    sh.CreateInput("specularColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*map(rf, spec)))
    sh.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(0)
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    if texture is not None:
        reader = UsdShade.Shader.Define(stage, path + "/STReader")
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        reader_out = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
        tex = UsdShade.Shader.Define(stage, path + "/Texture")
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(texture))
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader_out)
        tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("repeat")
        tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("repeat")
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
        tex.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(0.5, 0.5, 0.5, 1.0))
        rgb = tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
        diffuse.ConnectToSource(rgb)
    return mat


def bind(prim, material):
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)


def vec3f_array(a):
    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(r6(a), dtype=np.float32))


def extent_of(points):
    p = r6(points)
    return Vt.Vec3fArray([Gf.Vec3f(*map(float, p.min(axis=0))), Gf.Vec3f(*map(float, p.max(axis=0)))])


STATS = []  # (shot, prim path, triangles)


def add_mesh(stage, path, m, material=None, closed=True, double_sided=False, **xform):
    check_orientation(path, m, closed)
    um = UsdGeom.Mesh.Define(stage, path)
    um.CreatePointsAttr(vec3f_array(m["points"]))
    um.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(m["counts"]))
    um.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(m["indices"]))
    um.CreateExtentAttr(extent_of(m["points"]))
    if m["normals"] is not None:
        um.CreateNormalsAttr(vec3f_array(m["normals"]))
        um.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    if m["st"] is not None:
        pv = UsdGeom.PrimvarsAPI(um).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                  m["st_interp"])
        pv.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(r6(m["st"]), dtype=np.float32)))
    um.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    um.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    um.CreateDoubleSidedAttr(bool(double_sided))
    place(um, **xform)
    if material is not None:
        bind(um.GetPrim(), material)
    STATS.append((stage, path, triangle_count(m)))
    return um


def lin(t, t0, rate):
    return rate * (t - t0)


def write(stage, name, written):
    path = os.path.join(SHOT_DIR, name)
    stage.GetRootLayer().Export(path)
    tris = sum(n for s, _, n in STATS if s is stage)
    written.append((path, tris))


# ---------------------------------------------------------------------------
# Shots


def shot_helico(end=24):
    stage = new_stage(end=end)
    F = frames(stage)
    ground_diffuse = add_material(stage, "GroundDiffuse", (0.35, 0.42, 0.3), roughness=0.9)
    ground_metal = add_material(stage, "GroundMetal", (0.8, 0.8, 0.82), roughness=0.3, metallic=1.0)
    body_metal = add_material(stage, "BodyMetal", (0.9, 0.55, 0.3), roughness=0.25, metallic=1.0)
    blade_mat = add_material(stage, "Blade", (0.08, 0.08, 0.08), roughness=0.6)

    # ground: 12 x 12 cells, x < 0 quads (diffuse half), x > 0 cells split in triangles (metal half)
    g, centres = grid_xz(-6, 6, -6, 6, 12, 12, triangles=lambda cx, cz: cx > 0)
    ground = add_mesh(stage, "/World/Ground", g, ground_diffuse, closed=False)
    api = UsdShade.MaterialBindingAPI(ground.GetPrim())
    left = np.nonzero(centres < 0)[0].astype(np.int32)
    right = np.nonzero(centres > 0)[0].astype(np.int32)
    for sub_name, idx, mat in (("DiffuseHalf", left, ground_diffuse), ("MetalHalf", right, ground_metal)):
        subset = api.CreateMaterialBindSubset(sub_name, Vt.IntArray.FromNumpy(idx), UsdGeom.Tokens.face)
        bind(subset.GetPrim(), mat)
    api.SetMaterialBindSubsetsFamilyType(UsdGeom.Tokens.partition)

    UsdGeom.Xform.Define(stage, "/World/Helico")
    add_mesh(stage, "/World/Helico/Body", rounded_box((1.4, 0.6, 0.6), 0.4), body_metal,
             translate=(0, 1.2, 0))
    add_mesh(stage, "/World/Helico/Mast", cylinder(0.08, 0.3, n=16), body_metal,
             translate=(0, 1.9, 0))
    add_mesh(stage, "/World/Helico/TailBoom", cylinder(0.14, 3.2, n=24, axis="x"), body_metal,
             translate=(-2.6, 1.35, 0))
    add_mesh(stage, "/World/Helico/TailFin", box(0.3, 0.35, 0.02), body_metal,
             translate=(-4.0, 1.7, 0))
    rotor = UsdGeom.Xform.Define(stage, "/World/Helico/Rotor")
    place(rotor, translate=(0, 2.05, 0), rotate_y={t: lin(t, 1, 7.5) for t in F})
    add_mesh(stage, "/World/Helico/Rotor/Hub", cylinder(0.18, 0.14, n=24), body_metal)
    blade = box(1.25, 0.015, 0.09, center=(0.12 + 1.25, 0.0, 0.0))  # 2.5 x 0.03 x 0.18
    for i in range(4):
        add_mesh(stage, f"/World/Helico/Rotor/Blade{i}", blade, blade_mat, rotate_y=90.0 * i)

    add_camera(stage, eye=camera_eye((-0.5, 1.0, 0.5), 12.5, -35.0, 20.0), target=(-0.5, 1.0, 0.5))
    add_dome(stage, SKY_LAMPS, rotate_y=120.0)
    return stage


def camera_eye(target, distance, pitch, yaw):
    p, y = math.radians(pitch), math.radians(yaw)
    fwd = np.array([-math.cos(p) * math.sin(y), math.sin(p), -math.cos(p) * math.cos(y)])
    return tuple(np.asarray(target) - distance * fwd)


def shot_killeroo():
    stage = new_stage()
    F = frames(stage)
    checker = add_material(stage, "Checker", roughness=0.8, texture=CHECKER)
    knot_metal = add_material(stage, "KnotMetal", (0.95, 0.75, 0.4), roughness=0.25, metallic=1.0)
    blob_diffuse = add_material(stage, "BlobDiffuse", (0.7, 0.25, 0.2), roughness=0.8)
    strip_metal = add_material(stage, "StripMetal", (0.85, 0.85, 0.88), roughness=0.2, metallic=1.0)

    g, _ = grid_xz(-4, 4, -4, 4, 8, 8, st_scale=2.0)
    add_mesh(stage, "/World/Ground", g, checker, closed=False)
    add_mesh(stage, "/World/Strip", box(3.0, 0.01, 0.3, center=(0, 0.011, -2.8)), strip_metal)
    add_mesh(stage, "/World/Knot", torus_knot(), knot_metal,
             translate=(-1.3, 1.4, 0), rotate_y={t: lin(t, 1, 5.0) for t in F})
    add_mesh(stage, "/World/Blob", uv_sphere(0.75, 64, 64, radial=star_blob_radial), blob_diffuse,
             translate=(1.3, 1.35, 0), rotate_y={t: lin(t, 1, -4.0) for t in F})
    add_camera(stage, eye=(0.0, 2.6, 6.6), target=(0.0, 1.1, 0.0))
    add_dome(stage, SKY_LAMPS)
    return stage


def shot_car():
    stage = new_stage()
    F = frames(stage)
    paint = add_material(stage, "CarPaint", (0.75, 0.1, 0.08), roughness=0.25, metallic=1.0)
    tyre = add_material(stage, "Tyre", (0.05, 0.05, 0.05), roughness=0.9)
    chrome = add_material(stage, "Mirror", (0.95, 0.95, 0.95), roughness=0.0, metallic=1.0)
    asphalt = add_material(stage, "Ground", (0.45, 0.43, 0.4), roughness=0.9)

    g, _ = grid_xz(-10, 10, -10, 10, 10, 10)
    add_mesh(stage, "/World/Ground", g, asphalt, closed=False)
    UsdGeom.Xform.Define(stage, "/World/Car")
    add_mesh(stage, "/World/Car/Body", rounded_box((2.0, 0.35, 0.85), 0.25), paint,
             translate=(0, 0.75, 0))
    add_mesh(stage, "/World/Car/Cabin", rounded_box((1.0, 0.3, 0.75), 0.25), paint,
             translate=(-0.2, 1.35, 0))
    wheel = cylinder(0.36, 0.24, n=32, axis="z")
    for i, (x, z) in enumerate(((1.3, 0.86), (1.3, -0.86), (-1.3, 0.86), (-1.3, -0.86))):
        add_mesh(stage, f"/World/Car/Wheel{i}", wheel, tyre, translate=(x, 0.36, z))
    add_mesh(stage, "/World/MirrorBall", uv_sphere(0.5, 48, 24), chrome, translate=(-0.8, 0.5, 2.1))

    eye, target = {}, (0.0, 0.7, 0.0)
    for t in F:
        a = math.radians(20.0 + 90.0 * (t - 1) / 23.0)
        eye[t] = (7.0 * math.sin(a), 2.5, 7.0 * math.cos(a))
    add_camera(stage, eye=eye, target=target)
    add_dome(stage, SKY_LAMPS)
    return stage


def shot_static():
    stage = new_stage()
    ground_mat = add_material(stage, "Ground", (0.5, 0.5, 0.45), roughness=0.9)
    red = add_material(stage, "Red", (0.7, 0.2, 0.15), roughness=0.7)
    gold = add_material(stage, "Gold", (1.0, 0.78, 0.34), roughness=0.25, metallic=1.0)
    chrome = add_material(stage, "Mirror", (0.95, 0.95, 0.95), roughness=0.0, metallic=1.0)
    checker = add_material(stage, "Checker", roughness=0.8, texture=CHECKER)

    g, _ = grid_xz(-5, 5, -5, 5, 10, 10)
    add_mesh(stage, "/World/Ground", g, ground_mat, closed=False)
    add_mesh(stage, "/World/Box", box(0.5, 0.5, 0.5), red, translate=(-1.6, 0.5, -0.2))
    sphere = uv_sphere(0.6, 48, 24)
    add_mesh(stage, "/World/GlossySphere", sphere, gold, translate=(0.0, 0.6, 0.3))
    add_mesh(stage, "/World/MirrorSphere", sphere, chrome, translate=(1.5, 0.6, -0.3))
    add_mesh(stage, "/World/TexturedCube", box_face_varying_st(0.25, 0.25, 0.25), checker,
             translate=(-0.5, 0.25, 1.5))
    add_camera(stage, eye=(1.5, 2.8, 6.5), target=(0.0, 0.5, 0.2))
    add_dome(stage, SKY_LAMPS)
    return stage


def shot_nested():
    stage = new_stage()
    F = frames(stage)
    ground_mat = add_material(stage, "Ground", (0.5, 0.5, 0.5), roughness=0.9)
    blue = add_material(stage, "Blue", (0.2, 0.35, 0.8), roughness=0.7)
    steel = add_material(stage, "Steel", (0.85, 0.85, 0.88), roughness=0.3, metallic=1.0)

    g, _ = grid_xz(-4, 4, -4, 4, 8, 8)
    add_mesh(stage, "/World/Ground", g, ground_mat, closed=False)
    spinner = UsdGeom.Xform.Define(stage, "/World/Spinner")
    place(spinner, rotate_y={t: lin(t, 1, 3.75) for t in F})
    arm_a = UsdGeom.Xform.Define(stage, "/World/Spinner/ArmA")
    place(arm_a, translate={t: (1.0 + lin(t, 1, 0.05), 0.5, 0.0) for t in F})
    arm_b = UsdGeom.Xform.Define(stage, "/World/Spinner/ArmB")
    place(arm_b, translate={t: (-1.5, 0.5 + lin(t, 1, 0.02), 0.0) for t in F})
    cube = box(0.2, 0.2, 0.2)
    add_mesh(stage, "/World/Spinner/ArmA/Cube", cube, blue)
    add_mesh(stage, "/World/Spinner/ArmB/Cube", cube, steel)
    add_camera(stage, eye=(0.0, 4.5, 6.5), target=(0.0, 0.5, 0.0))
    add_dome(stage, SKY_SOFT)
    return stage


def shot_keyed():
    stage = new_stage()
    F = frames(stage)
    ground_mat = add_material(stage, "Ground", (0.5, 0.5, 0.5), roughness=0.9)
    blue = add_material(stage, "Blue", (0.2, 0.35, 0.8), roughness=0.7)
    g, _ = grid_xz(-4, 4, -4, 4, 4, 4)
    add_mesh(stage, "/World/Ground", g, ground_mat, closed=False)
    cube = box(0.2, 0.2, 0.2)
    add_mesh(stage, "/World/Hub", cube, blue, translate=(0.0, 1.0, 0.0),
             rotate_y={t: lin(t, 1, 20.0) for t in F})
    add_mesh(stage, "/World/Hub/ArmA", cube, blue, translate=(1.5, 0.0, 0.0))
    add_mesh(stage, "/World/Hub/ArmB", cube, blue, translate=(-1.5, 0.3, 0.0), rotate_xyz=(30.0, 0.0, 0.0))
    add_mesh(stage, "/World/Late", cube, blue, translate=(0.0, 0.5, -2.0),
             rotate_y={6: 0.0, 18: 180.0})
    add_mesh(stage, "/World/Late/Tip", cube, blue, translate=(0.8, 0.0, 0.0))
    add_camera(stage, eye=(0.0, 4.5, 6.5), target=(0.0, 0.5, 0.0))
    add_dome(stage, SKY_SOFT)
    return stage


def flag_points(xs, zs, t):
    x, z = np.meshgrid(xs, zs)
    phase = 2.0 * np.pi * (x / 2.0 - t / 24.0)
    y = 0.1 * np.sin(phase)
    vy = -0.2 * np.pi * np.cos(phase)  # d/dt per time code * 24 tc/s
    p = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    v = np.stack([np.zeros_like(x), vy, np.zeros_like(x)], axis=-1).reshape(-1, 3)
    return p, v


def shot_deform():
    stage = new_stage()
    F = frames(stage)
    ground_mat = add_material(stage, "Ground", (0.5, 0.5, 0.5), roughness=0.9)
    cloth = add_material(stage, "Cloth", (0.8, 0.3, 0.2), roughness=0.8)

    g, _ = grid_xz(-3, 3, -3, 3, 6, 6)
    add_mesh(stage, "/World/Ground", g, ground_mat, closed=False)
    # 20 x 10 quads in the local XZ plane, grid_xz point order (row-major in x, then z)
    flag, _ = grid_xz(-1, 1, -0.5, 0.5, 20, 10)
    xs, zs = np.linspace(-1, 1, 21), np.linspace(-0.5, 0.5, 11)
    p1, _ = flag_points(xs, zs, 1)
    flag["points"] = p1
    um = add_mesh(stage, "/World/Flag", flag, cloth, closed=False, double_sided=True,
                  translate=(0, 0.8, 0))
    pts_attr, ext_attr = um.GetPointsAttr(), um.GetExtentAttr()
    vel_attr = um.CreateVelocitiesAttr()
    for t in F:
        p, v = flag_points(xs, zs, float(t))
        pts_attr.Set(vec3f_array(p), Usd.TimeCode(t))
        vel_attr.Set(vec3f_array(v), Usd.TimeCode(t))
        ext_attr.Set(extent_of(p), Usd.TimeCode(t))
    add_camera(stage, eye=(0.6, 2.3, 3.3), target=(0.0, 0.75, 0.0))
    add_dome(stage, SKY_SOFT)
    return stage


def shot_motion():
    stage = new_stage(start=1, end=48, tcps=48.0, fps=24.0)
    F = frames(stage)
    ground_mat = add_material(stage, "Ground", (0.5, 0.5, 0.5), roughness=0.9)
    orange = add_material(stage, "Orange", (0.85, 0.45, 0.1), roughness=0.7)
    teal = add_material(stage, "Teal", (0.1, 0.6, 0.55), roughness=0.7)

    g, _ = grid_xz(-4, 16, -6, 4, 20, 10)
    add_mesh(stage, "/World/Ground", g, ground_mat, closed=False)
    add_mesh(stage, "/World/Cube", box(0.5, 0.5, 0.5), orange,
             translate={t: (lin(t, 1, 0.25), 0.5, 0.0) for t in F})
    add_mesh(stage, "/World/Rotor", box(1.2, 0.05, 0.15), teal,
             translate=(3.0, 1.5, -3.0), rotate_y={t: lin(t, 1, 2.5) for t in F})
    add_camera(stage, eye=(6.0, 7.0, 15.0), target=(6.0, 0.5, -1.0))
    add_dome(stage, CONSTANT)
    return stage


def shot_sweep(dome=SKY_LAMPS):
    stage = new_stage()
    F = frames(stage)
    ground_mat = add_material(stage, "Ground", (0.5, 0.5, 0.5), roughness=0.9)
    bar_mat = add_material(stage, "Bar", (0.2, 0.2, 0.22), roughness=0.8)
    g, _ = grid_xz(-4, 4, -4, 4, 8, 8)
    add_mesh(stage, "/World/Ground", g, ground_mat, closed=False)
    add_mesh(stage, "/World/Bar", box(1.2, 0.04, 0.04), bar_mat,
             translate=(0.0, 1.0, 0.0), rotate_y={t: lin(t, 1, 2.5) for t in F})
    add_camera(stage, eye=(0.0, 4.5, 3.5), target=(-0.2, 0.0, -0.4))
    add_dome(stage, dome)
    return stage


def shot_constant_env():
    stage = new_stage()
    ground_mat = add_material(stage, "Ground", (0.5, 0.5, 0.5), roughness=1.0)
    sphere_mat = add_material(stage, "Sphere", (0.8, 0.8, 0.8), roughness=1.0)
    g, _ = grid_xz(-10, 10, -10, 10, 4, 4)
    add_mesh(stage, "/World/Ground", g, ground_mat, closed=False)
    add_mesh(stage, "/World/Sphere", uv_sphere(1.0, 64, 32), sphere_mat, translate=(0.0, 1.0, 0.0))
    add_camera(stage, eye=(0.0, 2.0, 6.0), target=(0.0, 1.0, 0.0))
    add_dome(stage, CONSTANT)
    return stage


def shot_glossy():
    """Glossy spheres reflecting the three lamps, under a bar that sweeps its
    shadow across them: the highlights vary at pixel scale (the sparse modes'
    hardest case) and an occluder moves all the time."""
    stage = new_stage()
    F = frames(stage)
    ground_mat = add_material(stage, "Ground", (0.45, 0.45, 0.42), roughness=0.9)
    steel = add_material(stage, "Steel", (0.9, 0.9, 0.92), roughness=0.3, metallic=1.0)
    copper = add_material(stage, "Copper", (0.95, 0.6, 0.4), roughness=0.35, metallic=1.0)
    bar_mat = add_material(stage, "Bar", (0.15, 0.15, 0.17), roughness=0.7)
    g, _ = grid_xz(-5, 5, -5, 5, 10, 10)
    add_mesh(stage, "/World/Ground", g, ground_mat, closed=False)
    add_mesh(stage, "/World/SteelSphere", uv_sphere(0.8, 64, 32), steel, translate=(-0.5, 0.8, 0.0))
    add_mesh(stage, "/World/CopperSphere", uv_sphere(0.45, 48, 24), copper, translate=(1.0, 0.45, 0.6))
    add_mesh(stage, "/World/Bar", box(1.1, 0.05, 0.05), bar_mat,
             translate=(0.0, 2.4, 0.0), rotate_y={t: lin(t, 1, 7.5) for t in F})
    add_camera(stage, eye=(0.4, 1.7, 4.6), target=(0.1, 0.7, 0.0))
    add_dome(stage, SKY_LAMPS)
    return stage


def shot_arrival():
    """A thin bar slides over a glossy plane into the path from the plane's
    lamp60 highlight to the lamp, and stops there at frame 9: the highlight's
    points were shaded before the bar entered their lobe (no occluder seen,
    B_t = 0), and the bar covers too little of the lobe for the
    occlusion-ratio test, so only the key-light probe can drop them."""
    stage = new_stage(end=12)
    F = frames(stage)
    plane_mat = add_material(stage, "Steel", (0.9, 0.9, 0.92), roughness=0.4, metallic=1.0)
    bar_mat = add_material(stage, "Bar", (0.15, 0.15, 0.17), roughness=0.7)
    g, _ = grid_xz(-5, 5, -5, 5, 10, 10)
    add_mesh(stage, "/World/Plane", g, plane_mat, closed=False)
    # lamp60 is towards (0.25, 0.866, 0.433): the path from the origin
    # crosses height 1 at (0.289, 1, 0.5)
    add_mesh(stage, "/World/Bar", box(0.035, 0.035, 1.0), bar_mat,
             translate={t: (min(-1.2 + 0.1875 * (t - 1), 0.3), 1.0, 0.5) for t in F})
    # the camera sees lamp60's reflection at the origin
    add_camera(stage, eye=(-0.625, 2.165, -1.0825), target=(0.0, 0.0, 0.0))
    add_dome(stage, SKY_LAMPS)
    return stage


SHOTS = [
    ("helico.usda", shot_helico),
    # the rotor spins for 240 frames under a static camera: the long-shot
    # benchmark of the cache's per-frame cost
    ("helico_long.usda", lambda: shot_helico(end=240)),
    ("killeroo.usda", shot_killeroo),
    ("car.usda", shot_car),
    ("static.usda", shot_static),
    ("nested.usda", shot_nested),
    ("deform.usda", shot_deform),
    ("motion.usda", shot_motion),
    ("constant_env.usda", shot_constant_env),
    ("sweep.usda", shot_sweep),
    ("sweep_sky.usda", lambda: shot_sweep(CONSTANT)),
    ("keyed.usda", shot_keyed),
    ("glossy.usda", shot_glossy),
    ("arrival.usda", shot_arrival),
]


# ---------------------------------------------------------------------------
# Bad inputs: a minimal valid shot as text, with one defect each.

BAD_TEMPLATE = """#usda 1.0
(
    defaultPrim = "World"
    endTimeCode = 24
    framesPerSecond = 24
    metersPerUnit = 1
    startTimeCode = 1
    timeCodesPerSecond = 24
    upAxis = "Y"
)

def Xform "World"
{{
{camera}
    def DomeLight "Dome"
    {{
        color3f inputs:color = (1, 1, 1)
        float inputs:exposure = 0
        float inputs:intensity = 1
        asset inputs:texture:file = @{dome_texture}@
        token inputs:texture:format = "latlong"
    }}

    def Scope "Looks"
    {{
        def Material "Grey"
        {{
            token outputs:surface.connect = </World/Looks/Grey/PreviewSurface.outputs:surface>

            def Shader "PreviewSurface"
            {{
                uniform token info:id = "UsdPreviewSurface"
                color3f inputs:diffuseColor = (0.5, 0.5, 0.5)
                float inputs:metallic = 0
                float inputs:roughness = 0.5
                color3f inputs:specularColor = (0, 0, 0)
                int inputs:useSpecularWorkflow = 0
                token outputs:surface
            }}
        }}
    }}

    def Mesh "Ground" (
        prepend apiSchemas = ["MaterialBindingAPI"]
    )
    {{
        float3[] extent = [(-5, 0, -5), (5, 0, 5)]
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        rel material:binding = </World/Looks/Grey>
        uniform token orientation = "rightHanded"
        point3f[] points = [(-5, 0, -5), (-5, 0, 5), (5, 0, 5), (5, 0, -5)]
        uniform token subdivisionScheme = "none"
    }}

    def Mesh "Box" (
        prepend apiSchemas = ["MaterialBindingAPI"]
    )
    {{
        float3[] extent = [(-0.5, -0.5, -0.5), (0.5, 0.5, 0.5)]
        int[] faceVertexCounts = [4, 4, 4, 4, 4, 4]
        int[] faceVertexIndices = [{box_indices}]
        rel material:binding = <{box_binding}>
        uniform token orientation = "rightHanded"
        point3f[] points = [{box_points}]
        uniform token subdivisionScheme = "none"
{box_xform}    }}
}}
"""

BAD_CAMERA = """    def Camera "Camera"
    {
        float2 clippingRange = (0.1, 1000)
        float focalLength = 35
        float horizontalAperture = 36
        token projection = "perspective"
        float verticalAperture = 20.25
        float3 xformOp:rotateXYZ = (-20, 0, 0)
        double3 xformOp:translate = (0, 2.5, 6)
        uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ"]
    }
"""

BOX_POINTS = ("(-0.5, -0.5, -0.5), (-0.5, -0.5, 0.5), (-0.5, 0.5, -0.5), (-0.5, 0.5, 0.5), "
              "(0.5, -0.5, -0.5), (0.5, -0.5, 0.5), (0.5, 0.5, -0.5), (0.5, 0.5, 0.5)")
BOX_INDICES = "0, 1, 3, 2, 4, 6, 7, 5, 0, 4, 5, 1, 2, 3, 7, 6, 0, 2, 6, 4, 1, 5, 7, 3"
BOX_XFORM = ("        double3 xformOp:translate = (0, 0.5, 0)\n"
             "        uniform token[] xformOpOrder = [\"xformOp:translate\"]\n")


def bad_text(**defect):
    fields = {"camera": BAD_CAMERA, "dome_texture": CONSTANT, "box_indices": BOX_INDICES,
              "box_points": BOX_POINTS, "box_binding": "/World/Looks/Grey", "box_xform": BOX_XFORM}
    fields.update(defect)
    return BAD_TEMPLATE.format(**fields)


def bad_fixtures():
    good = bad_text()
    syntax = good.replace('def Mesh "Box" (', 'def Mesh "Box" ((', 1)  # unbalanced paren
    assert syntax != good
    return {
        "syntax_error.usda": syntax,
        "nan_matrix.usda": bad_text(box_xform=(
            "        matrix4d xformOp:transform = ( (1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), "
            "(nan, 0.5, 0, 1) )\n"
            "        uniform token[] xformOpOrder = [\"xformOp:transform\"]\n")),
        "nan_point.usda": bad_text(box_points=BOX_POINTS.replace("(0.5, 0.5, 0.5)", "(0.5, nan, 0.5)")),
        "missing_texture.usda": bad_text(dome_texture="../envmaps/does_not_exist.exr"),
        "no_camera.usda": bad_text(camera=""),
        "unknown_binding.usda": bad_text(box_binding="/World/Looks/DoesNotExist"),
        "face_index_out_of_range.usda": bad_text(box_indices=BOX_INDICES.replace("7, 3", "8, 3")),
        "start_after_end.usda": edit(good, "startTimeCode = 1", "startTimeCode = 30"),
        "start_nan.usda": edit(good, "startTimeCode = 1", "startTimeCode = nan"),
        "huge_range.usda": edit(good, "endTimeCode = 24", "endTimeCode = 1000000000000"),
        "roughness_color.usda": edit(good, "float inputs:roughness = 0.5",
                                     "color3f inputs:roughness = (0.5, 0.5, 0.5)"),
        "diffuse_float.usda": edit(good, "color3f inputs:diffuseColor = (0.5, 0.5, 0.5)",
                                   "float inputs:diffuseColor = 0.5"),
        "intensity_string.usda": edit(good, "float inputs:intensity = 1",
                                      'string inputs:intensity = "bright"'),
        "metallic_2.usda": edit(good, "float inputs:metallic = 0", "float inputs:metallic = 2"),
        "roughness_negative.usda": edit(good, "float inputs:roughness = 0.5",
                                        "float inputs:roughness = -1"),
    }, good


def edit(text, old, new):
    """`text` with its one occurrence of `old` replaced."""
    assert text.count(old) == 1, old
    return text.replace(old, new)


# ---------------------------------------------------------------------------


def main():
    os.makedirs(SHOT_DIR, exist_ok=True)
    os.makedirs(BAD_DIR, exist_ok=True)
    written = []
    lamp_lines = []
    for name, fn in SHOTS:
        stage = fn()
        write(stage, name, written)
        dome = UsdLux.DomeLight(stage.GetPrimAtPath("/World/Dome"))
        if dome.GetTextureFileAttr().Get().path == SKY_LAMPS:
            m = UsdGeom.XformCache(Usd.TimeCode(stage.GetStartTimeCode())).GetLocalToWorldTransform(
                dome.GetPrim())
            dirs = []
            for lamp, el, az in LAMPS:
                e, a = math.radians(el), math.radians(az)
                d = m.TransformDir(Gf.Vec3d(math.cos(e) * math.sin(a), math.sin(e), math.cos(e) * math.cos(a)))
                d = r6(list(d))
                dirs.append(f"{lamp} ({d[0]:+.6f}, {d[1]:+.6f}, {d[2]:+.6f})")
            lamp_lines.append(f"  {name}: " + ", ".join(dirs))
    bad, _ = bad_fixtures()
    bad_written = []
    for name in sorted(bad):
        path = os.path.join(BAD_DIR, name)
        with open(path, "w") as f:
            f.write(bad[name])
        bad_written.append(path)

    print("wrote:")
    total = 0
    for path, tris in written:
        size = os.path.getsize(path)
        total += size
        print(f"  {os.path.relpath(path, ROOT)}  {size} bytes  {tris} triangles")
    for path in bad_written:
        size = os.path.getsize(path)
        total += size
        print(f"  {os.path.relpath(path, ROOT)}  {size} bytes")
    print(f"  total {total} bytes")
    print("sky_lamps.exr lamp directions in world space (towards the lamp):")
    print("\n".join(lamp_lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
