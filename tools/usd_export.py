#!/usr/bin/env python3
"""Export a USD shot to fresco's scene JSON plus a binary geometry sidecar.

    usd_export.py SHOT.usda -o OUT.json [--camera /World/Camera]

Writes OUT.json (described exactly by schemas/scene.schema.json) and OUT.bin
(little-endian f32/u32 arrays addressed by the JSON's {offset, count} views).
Output is deterministic: the same stage gives the same bytes.

What is exported (README.md, "The scene contract"):
  - stage metadata: timeCodesPerSecond, framesPerSecond, start/end time codes,
    upAxis, metersPerUnit;
  - every visible UsdGeomMesh of default or render purpose (instance proxies
    included), triangulated (fan for convex faces, ear clipping for concave
    ones; holeIndices faces are not rendered), with normals and the `st` primvar expanded to
    triangle corners, GeomSubset material bindings, and its WORLD transform
    (UsdGeomXformCache, so parent animation composes) at every integer frame of
    the range, one handle frame on each side, and every authored xform sample of
    the prim or its ancestors inside that span;
  - every PointInstancer instance as its own prim (INSTANCER[i]/PROTOTYPE/...),
    sharing the prototype's mesh, with its world transform per sample;
  - time-sampled points (and authored `velocities`) of deforming meshes;
  - the camera (--camera, else the render settings' `camera`, else the first
    UsdGeomCamera), the dome light and the UsdPreviewSurface materials;
  - the render settings (resolution, pixelAspectRatio) of the UsdRenderSettings
    prim that the stage's `renderSettingsPrimPath` names, else of the first one.

Errors go to stderr as `FILE: PRIM: FIELD: message`, exit status 2. What is
not rendered (subdivision, lights other than the dome, emission, the rendered
camera's open shutter) is warned about on stderr as
`FILE: PRIM: FIELD: warning: message` and listed in the JSON's `warnings`;
with --strict each one is an error instead.
"""

import argparse
import json
import math
import os
import re
import struct
import sys

from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdRender, UsdShade


class ExportError(Exception):
    def __init__(self, prim, field, message):
        super().__init__(message)
        self.prim = prim
        self.field = field
        self.message = message


def fail(prim, field, message):
    raise ExportError(str(prim), field, message)


# Warnings of this export, in order: (prim, field, message). They go to stderr
# as `FILE: PRIM: FIELD: warning: message` and into the scene JSON's
# `warnings`; with --strict the first one is an error instead (exit 2).
WARNINGS = []
STRICT = False


def warn(source, prim, field, message):
    if STRICT:
        fail(prim, field, f"{message} (an error with --strict)")
    WARNINGS.append({"prim": str(prim), "field": field, "message": message})
    print(f"{source}: {prim}: {field}: warning: {message}", file=sys.stderr)


# --------------------------------------------------------------------------
# Binary sidecar: identical arrays are stored once, so identical meshes share
# their bytes (and the renderer can share their acceleration structure).


class Sidecar:
    def __init__(self):
        self.data = bytearray()
        self.views = {}

    def add(self, fmt, values, count):
        payload = struct.pack("<%d%s" % (len(values), fmt), *values)
        key = (fmt, payload)
        if key not in self.views:
            self.views[key] = {"offset": len(self.data), "count": count}
            self.data += payload
        return dict(self.views[key])


def check_finite(values, prim, field, stride=1):
    for i, x in enumerate(values):
        if not math.isfinite(x):
            where = f"element {i // stride}, component {i % stride}" if stride > 1 else f"component {i}"
            fail(prim, field, f"non-finite value {x} at {where}")


def type_name(value):
    return "a string" if isinstance(value, str) else f"{type(value).__name__} {value!r}"


def number(value, prim, field):
    """A finite number, or a named failure (a value authored with another
    type, a vector, a string or None is not one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        fail(prim, field, f"expected a number, got {type_name(value)}")
    value = float(value)
    if not math.isfinite(value):
        fail(prim, field, f"non-finite value {value}")
    return value


def numbers(value, count, prim, field):
    """`count` finite numbers (a color3f, a float4), or a named failure."""
    try:
        items = list(value) if not isinstance(value, (str, bytes)) else None
    except TypeError:
        items = None
    if items is None or len(items) != count:
        fail(prim, field, f"expected {count} numbers, got {type_name(value)}")
    return [number(c, prim, f"{field}[{i}]") for i, c in enumerate(items)]


def flat3(vecs):
    return [float(c) for v in vecs for c in (v[0], v[1], v[2])]


def flat2(vecs):
    return [float(c) for v in vecs for c in (v[0], v[1])]


def matrix_list(m, prim, field):
    values = [float(m[i][j]) for i in range(4) for j in range(4)]
    check_finite(values, prim, field)
    return values


# --------------------------------------------------------------------------
# Time


# The renderer's limit of frames one command evaluates (src/cli/frames.rs):
# a longer range cannot be sampled at every frame.
MAX_FRAMES = 1_000_000


def frame_times(stage):
    """Integer frames of the range plus one handle frame on each side."""
    start = number(stage.GetStartTimeCode(), "/", "startTimeCode")
    end = number(stage.GetEndTimeCode(), "/", "endTimeCode")
    if start > end:
        fail("/", "startTimeCode", f"{start:g} is after endTimeCode {end:g}")
    if end - start + 1 > MAX_FRAMES:
        fail("/", "endTimeCode", f"the range {start:g}-{end:g} holds more than {MAX_FRAMES} frames")
    first, last = math.floor(start) - 1, math.ceil(end) + 1
    return [float(t) for t in range(first, last + 1)], (float(first), float(last))


def xform_sample_times(prim, frames, span):
    """Times at which `prim`'s world transform is sampled: one time if no
    transform on its ancestor chain varies, else every frame plus every
    authored sample inside the span."""
    authored = set()
    varying = False
    p = prim
    while p and not p.IsPseudoRoot():
        xf = UsdGeom.Xformable(p)
        if xf and xf.TransformMightBeTimeVarying():
            varying = True
            interval = Gf.Interval(span[0], span[1])
            authored.update(xf.GetTimeSamplesInInterval(interval))
        p = p.GetParent()
    if not varying:
        return [frames[1] if len(frames) > 1 else frames[0]]
    return sorted(set(frames) | {float(t) for t in authored})


def attr_sample_times(attr, frames, span):
    interval = Gf.Interval(span[0], span[1])
    return sorted(set(frames) | {float(t) for t in attr.GetTimeSamplesInInterval(interval)})


def world_xform_samples(prim, times):
    matrices = []
    for t in times:
        cache = UsdGeom.XformCache(Usd.TimeCode(t))
        m = cache.GetLocalToWorldTransform(prim)
        matrices.append(matrix_list(m, prim.GetPath(), "xformOp (world transform at t=%g)" % t))
    return {"times": times, "matrices": matrices}


# --------------------------------------------------------------------------
# Meshes


def polygon_normal(pts):
    """Newell's normal of a polygon (3D points in order): its direction is the
    side the polygon is counter-clockwise seen from, for any simple polygon."""
    nx = ny = nz = 0.0
    n = len(pts)
    for i in range(n):
        x0, y0, z0 = pts[i]
        x1, y1, z1 = pts[(i + 1) % n]
        nx += (y0 - y1) * (z0 + z1)
        ny += (z0 - z1) * (x0 + x1)
        nz += (x0 - x1) * (y0 + y1)
    return nx, ny, nz


def project_to_plane(pts, normal):
    """2D coordinates in the polygon's own plane (dropping the normal's
    dominant axis), oriented so that the polygon is counter-clockwise."""
    ax = max(range(3), key=lambda k: abs(normal[k]))
    u, v = [(1, 2), (2, 0), (0, 1)][ax]
    flip = normal[ax] < 0
    return [((p[v], p[u]) if flip else (p[u], p[v])) for p in pts]


def cross2(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def ear_clip(pts2):
    """Triangles (as index triples into pts2, in polygon order) of a simple
    counter-clockwise polygon, by ear clipping; None if no ear is found (a
    self-intersecting or degenerate polygon)."""
    remaining = list(range(len(pts2)))
    tris = []
    while len(remaining) > 3:
        m = len(remaining)
        for k in range(m):
            a, b, c = remaining[k - 1], remaining[k], remaining[(k + 1) % m]
            pa, pb, pc = pts2[a], pts2[b], pts2[c]
            if cross2(pa, pb, pc) <= 0:
                continue  # reflex or degenerate corner: not an ear
            inside = False
            for j in remaining:
                if j in (a, b, c):
                    continue
                q = pts2[j]
                if cross2(pa, pb, q) >= 0 and cross2(pb, pc, q) >= 0 and cross2(pc, pa, q) >= 0:
                    inside = True
                    break
            if not inside:
                tris.append((a, b, c))
                del remaining[k]
                break
        else:
            return None
    tris.append(tuple(remaining))
    return tris


def face_triangles(pts):
    """Triangles (local corner triples) of one face whose corner positions are
    `pts`: the fan for a convex face (what it always was), ear clipping in the
    face's own plane for a concave one, so no triangle covers area outside it."""
    n = len(pts)
    fan = [(0, k, k + 1) for k in range(1, n - 1)]
    if n == 3:
        return fan
    normal = polygon_normal(pts)
    if not any(normal):
        return fan  # degenerate (zero area): nothing to cover
    pts2 = project_to_plane(pts, normal)
    if all(cross2(pts2[i - 1], pts2[i], pts2[(i + 1) % n]) >= 0 for i in range(n)):
        return fan
    return ear_clip(pts2) or fan


def triangulate(prim, counts, indices, points, holes, left_handed):
    """Triangulation (fan for convex faces, ear clipping in the face's plane
    for concave ones). Faces listed in `holes` (UsdGeomMesh holeIndices: face
    indices not to render) produce no triangles. Returns (triangles,
    corner_of_face_vertex, face_of_tri), where corners index the original
    face-vertex array."""
    num_points = len(points)
    if sum(counts) != len(indices):
        fail(prim, "faceVertexCounts",
             f"counts sum to {sum(counts)} but faceVertexIndices has {len(indices)} entries")
    for i, ix in enumerate(indices):
        if ix < 0 or ix >= num_points:
            fail(prim, "faceVertexIndices",
                 f"index {ix} at position {i} is out of range ({num_points} points)")
    holes = set(holes)
    tris, corners, faces = [], [], []
    base = 0
    for f, n in enumerate(counts):
        if n < 3:
            fail(prim, "faceVertexCounts", f"face {f} has {n} vertices (at least 3 needed)")
        if f not in holes:
            face_pts = [points[indices[base + k]] for k in range(n)]
            for (i, j, k) in face_triangles(face_pts):
                c = (base + i, base + j, base + k)
                if left_handed:
                    c = (c[0], c[2], c[1])
                corners.append(c)
                tris.append(tuple(indices[i] for i in c))
                faces.append(f)
        base += n
    return tris, corners, faces


def expand_primvar(prim, field, values, interpolation, corners, faces, indices, num_points):
    """Per-triangle-corner values of a primvar of any interpolation."""
    out = []
    for tri, (c, f) in enumerate(zip(corners, faces)):
        for fv in c:
            if interpolation in ("vertex", "varying"):
                i = indices[fv]
                if len(values) != num_points:
                    fail(prim, field, f"{len(values)} values for {num_points} points ({interpolation})")
            elif interpolation == "faceVarying":
                i = fv
                if len(values) != len(indices):
                    fail(prim, field, f"{len(values)} values for {len(indices)} face-vertices (faceVarying)")
            elif interpolation == "uniform":
                i = f
            elif interpolation == "constant":
                i = 0
            else:
                fail(prim, field, f"unsupported interpolation '{interpolation}'")
            if i >= len(values):
                fail(prim, field, f"index {i} out of range ({len(values)} values)")
            out.append(values[i])
    return out


def mesh_normals(mesh, prim):
    pv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
    if pv and pv.HasAuthoredValue():
        return pv.ComputeFlattened(Usd.TimeCode.Default()), pv.GetInterpolation(), "primvars:normals"
    attr = mesh.GetNormalsAttr()
    if attr.HasAuthoredValue():
        return attr.Get(Usd.TimeCode.EarliestTime()), mesh.GetNormalsInterpolation(), "normals"
    return None, None, None


def export_mesh(mesh, prim, sidecar, frames, span, t0, source):
    points_attr = mesh.GetPointsAttr()
    points = points_attr.Get(Usd.TimeCode(t0)) or points_attr.Get(Usd.TimeCode.EarliestTime())
    if points is None or len(points) == 0:
        return None
    scheme = mesh.GetSubdivisionSchemeAttr().Get()
    if scheme != UsdGeom.Tokens.none:
        # unauthored, USD's fallback is catmullClark: author "none" for a polygon mesh
        authored = "" if mesh.GetSubdivisionSchemeAttr().HasAuthoredValue() else " (USD's fallback; author \"none\" for a polygon mesh)"
        warn(source, prim.GetPath(), "subdivisionScheme",
             f"'{scheme}'{authored} is not subdivided: rendered as its control mesh")
    counts = list(mesh.GetFaceVertexCountsAttr().Get(Usd.TimeCode(t0)) or [])
    indices = list(mesh.GetFaceVertexIndicesAttr().Get(Usd.TimeCode(t0)) or [])
    holes = list(mesh.GetHoleIndicesAttr().Get() or [])
    left = mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
    pts = flat3(points)
    check_finite(pts, prim.GetPath(), "points", 3)
    tris, corners, faces = triangulate(prim.GetPath(), counts, indices,
                                     [tuple(points[i]) for i in range(len(points))], holes, left)
    if not tris:
        return None
    out = {
        "points": sidecar.add("f", pts, len(points)),
        "triangles": sidecar.add("I", [i for t in tris for i in t], len(tris)),
    }
    normals, interp, field = mesh_normals(mesh, prim)
    if normals is not None and len(normals) > 0:
        per_corner = expand_primvar(prim.GetPath(), field, normals, interp, corners, faces, indices, len(points))
        values = flat3(per_corner)
        check_finite(values, prim.GetPath(), field)
        out["normals"] = sidecar.add("f", values, len(per_corner))
    st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    if st and st.HasAuthoredValue():
        uvs = st.ComputeFlattened(Usd.TimeCode(t0))
        per_corner = expand_primvar(prim.GetPath(), "primvars:st", uvs, st.GetInterpolation(),
                                    corners, faces, indices, len(points))
        values = flat2(per_corner)
        check_finite(values, prim.GetPath(), "primvars:st")
        out["uvs"] = sidecar.add("f", values, len(per_corner))
    deformation = None
    if points_attr.GetNumTimeSamples() > 1:
        deformation = export_deformation(mesh, prim, sidecar, frames, span, len(points))
    return out, faces, deformation


def export_deformation(mesh, prim, sidecar, frames, span, num_points):
    points_attr = mesh.GetPointsAttr()
    times = attr_sample_times(points_attr, frames, span)
    vel_attr = mesh.GetVelocitiesAttr()
    has_vel = vel_attr.HasAuthoredValue()
    samples = {"times": times, "points": []}
    if has_vel:
        samples["velocities"] = []
    for t in times:
        p = points_attr.Get(Usd.TimeCode(t))
        if p is None or len(p) != num_points:
            fail(prim.GetPath(), "points", f"{0 if p is None else len(p)} points at t={t:g}, topology has {num_points}")
        values = flat3(p)
        check_finite(values, prim.GetPath(), f"points (t={t:g})", 3)
        samples["points"].append(sidecar.add("f", values, num_points))
        if has_vel:
            v = vel_attr.Get(Usd.TimeCode(t))
            if v is None or len(v) != num_points:
                fail(prim.GetPath(), "velocities", f"{0 if v is None else len(v)} velocities at t={t:g} for {num_points} points")
            values = flat3(v)
            check_finite(values, prim.GetPath(), f"velocities (t={t:g})", 3)
            samples["velocities"].append(sidecar.add("f", values, num_points))
    return samples


# --------------------------------------------------------------------------
# Materials


def check_binding_targets(prim):
    """A binding whose target is missing is an authoring error, not 'unbound'."""
    p = prim
    while p and not p.IsPseudoRoot():
        rel = UsdShade.MaterialBindingAPI(p).GetDirectBindingRel()
        if rel and rel.HasAuthoredTargets():
            for target in rel.GetTargets():
                tp = p.GetStage().GetPrimAtPath(target)
                if not tp or not tp.IsA(UsdShade.Material):
                    fail(p.GetPath(), "material:binding",
                         f"target <{target}> is not a UsdShadeMaterial (does it exist?)")
        p = p.GetParent()


def bound_material(prim):
    check_binding_targets(prim)
    material, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    return material if material else None


def input_value(shader, name, default):
    inp = shader.GetInput(name)
    if not inp:
        return default, None
    if inp.HasConnectedSource():
        source, _, _ = inp.GetConnectedSource()
        return default, UsdShade.Shader(source.GetPrim())
    value = inp.Get()
    return (default if value is None else value), None


def texture_record(tex_shader, source, material_path):
    file_input = tex_shader.GetInput("file")
    asset = file_input.Get() if file_input else None
    if asset is None or not asset.path:
        fail(tex_shader.GetPath(), "inputs:file", "texture has no file")
    resolved = asset.resolvedPath
    if not resolved or not os.path.isfile(resolved):
        fail(tex_shader.GetPath(), "inputs:file", f"texture file '{asset.path}' not found")
    record = {"file": resolved}
    for name, key in (("wrapS", "wrapS"), ("wrapT", "wrapT")):
        value, _ = input_value(tex_shader, name, None)
        if value is not None:
            record[key] = str(value)
    for name in ("scale", "bias"):
        value, _ = input_value(tex_shader, name, None)
        if value is not None:
            record[name] = numbers(value, 4, tex_shader.GetPath(), "inputs:" + name)
    return record


def export_material(material, source):
    path = material.GetPath()
    shader = material.ComputeSurfaceSource()[0]
    if not shader:
        fail(path, "outputs:surface", "material has no surface shader")
    shader_id = shader.GetIdAttr().Get()
    if shader_id != "UsdPreviewSurface":
        fail(shader.GetPath(), "info:id", f"unsupported surface shader '{shader_id}' (UsdPreviewSurface only)")
    record = {"path": str(path), "kind": "previewSurface"}
    diffuse, diffuse_src = input_value(shader, "diffuseColor", Gf.Vec3f(0.18, 0.18, 0.18))
    record["diffuseColor"] = numbers(diffuse, 3, shader.GetPath(), "inputs:diffuseColor")
    if diffuse_src is not None:
        if diffuse_src.GetIdAttr().Get() == "UsdUVTexture":
            record["diffuseColor"] = [1.0, 1.0, 1.0]
            record["diffuseTexture"] = texture_record(diffuse_src, source, path)
        else:
            warn(source, shader.GetPath(), "inputs:diffuseColor",
                 f"connected to unsupported '{diffuse_src.GetIdAttr().Get()}', using the fallback")
    for name, default in (("roughness", 0.5), ("metallic", 0.0)):
        value, src = input_value(shader, name, default)
        if src is not None:
            warn(source, shader.GetPath(), "inputs:" + name, "texture-driven values are not supported; using the constant")
        # passed on as authored: the scene loader owns the valid ranges
        record[name] = number(value, shader.GetPath(), "inputs:" + name)
    emissive, emissive_src = input_value(shader, "emissiveColor", Gf.Vec3f(0.0, 0.0, 0.0))
    if emissive_src is not None:
        warn(source, shader.GetPath(), "inputs:emissiveColor",
             "emission is not supported (texture-driven); the surface does not emit")
    elif any(c != 0 for c in numbers(emissive, 3, shader.GetPath(), "inputs:emissiveColor")):
        warn(source, shader.GetPath(), "inputs:emissiveColor",
             f"emission is not supported; the surface does not emit {tuple(float(c) for c in emissive)}")
    spec, _ = input_value(shader, "specularColor", Gf.Vec3f(0.0, 0.0, 0.0))
    record["specularColor"] = numbers(spec, 3, shader.GetPath(), "inputs:specularColor")
    workflow, _ = input_value(shader, "useSpecularWorkflow", 0)
    record["useSpecularWorkflow"] = number(workflow, shader.GetPath(), "inputs:useSpecularWorkflow") != 0
    return record


def subset_slots(mesh, prim, faces, slots, materials, source):
    """Per-triangle material slot from GeomSubsets of family materialBind."""
    subsets = UsdShade.MaterialBindingAPI(prim).GetMaterialBindSubsets()
    if not subsets:
        return None
    face_slot = {}
    for subset in subsets:
        material = bound_material(subset.GetPrim())
        if material is None:
            continue
        mpath = str(material.GetPath())
        if mpath not in materials:
            materials[mpath] = export_material(material, source)
        if mpath not in slots:
            slots.append(mpath)
        slot = slots.index(mpath)
        for f in subset.GetIndicesAttr().Get() or []:
            face_slot[int(f)] = slot
    return [face_slot.get(f, 0) for f in faces]


# --------------------------------------------------------------------------
# Camera and dome


def sampled_scalar(attr, frames, span, t0):
    if attr.GetNumTimeSamples() > 1:
        times = attr_sample_times(attr, frames, span)
    else:
        times = [t0]
    prim, field = attr.GetPrim().GetPath(), attr.GetName()
    return {"times": times, "values": [number(attr.Get(Usd.TimeCode(t)), prim, field) for t in times]}


def stage_render_settings(stage):
    """The stage's UsdRenderSettings prim, or None: the one its
    `renderSettingsPrimPath` metadata names, else the first in traversal
    order (several without the metadata: the first)."""
    named = stage.GetMetadata("renderSettingsPrimPath") if stage.HasAuthoredMetadata("renderSettingsPrimPath") else ""
    if named:
        prim = stage.GetPrimAtPath(named) if Sdf.Path.IsValidPathString(named) else None
        if not prim or not prim.IsA(UsdRender.Settings):
            fail("/", "renderSettingsPrimPath", f"<{named}> is not a UsdRenderSettings prim (does it exist?)")
        return UsdRender.Settings(prim)
    for prim in stage.Traverse():
        if prim.IsA(UsdRender.Settings):
            return UsdRender.Settings(prim)
    return None


def export_render_settings(settings):
    """The settings' resolution and pixel aspect ratio, as authored or USD's
    fallbacks (what husk renders); the loader owns the valid ranges."""
    where = settings.GetPath()
    resolution = settings.GetResolutionAttr().Get()
    if resolution is None or len(resolution) != 2 or not all(isinstance(c, int) for c in resolution):
        fail(where, "resolution", f"expected two whole numbers, got {type_name(resolution)}")
    return {
        "path": str(where),
        "resolution": [int(resolution[0]), int(resolution[1])],
        "pixelAspectRatio": number(settings.GetPixelAspectRatioAttr().Get(), where, "pixelAspectRatio"),
    }


def chosen_camera(stage, wanted, settings):
    """The camera to render: `--camera` if given, else the render settings'
    `camera` relationship if authored, else the first UsdGeomCamera."""
    if wanted:
        prim = stage.GetPrimAtPath(wanted) if Sdf.Path.IsValidPathString(wanted) and wanted.startswith("/") else None
        if not prim or not prim.IsActive() or not prim.IsA(UsdGeom.Camera):
            fail(wanted, "--camera", "no UsdGeomCamera at this path")
        return prim
    if settings is not None:
        targets = settings.GetCameraRel().GetForwardedTargets()
        if len(targets) > 1:
            fail(settings.GetPath(), "camera", f"{len(targets)} targets; the relationship names one camera")
        if targets:
            prim = stage.GetPrimAtPath(targets[0])
            if not prim or not prim.IsA(UsdGeom.Camera):
                fail(settings.GetPath(), "camera", f"target <{targets[0]}> is not a UsdGeomCamera (does it exist?)")
            return prim
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Camera):
            return prim
    fail("/", "camera", "the stage has no UsdGeomCamera")


def warn_shutter(source, prim, settings, t0):
    """An open shutter asks for motion blur, which is not rendered (each frame
    is an instant): a warning, unless the render settings turn blur off."""
    cam = UsdGeom.Camera(prim)
    attrs = (cam.GetShutterOpenAttr(), cam.GetShutterCloseAttr())
    if not any(a.HasAuthoredValue() for a in attrs):
        return
    at = Usd.TimeCode(t0)
    shutter_open, shutter_close = (number(a.Get(at), prim.GetPath(), a.GetName()) for a in attrs)
    if shutter_open == shutter_close:
        return
    if settings is not None and (settings.GetDisableMotionBlurAttr().Get()
                                 or settings.GetInstantaneousShutterAttr().Get()):
        return
    warn(source, prim.GetPath(), "shutter:open",
         f"shutter open from {shutter_open:g} to {shutter_close:g}: motion blur is not rendered "
         "(each frame is the instant of its time code)")


def export_camera(prim, frames, span, t0):
    cam = UsdGeom.Camera(prim)
    if cam.GetProjectionAttr().Get() != UsdGeom.Tokens.perspective:
        fail(prim.GetPath(), "projection", "only perspective cameras are supported")
    at = Usd.TimeCode(t0)
    where = prim.GetPath()
    record = {
        "path": str(prim.GetPath()),
        "xform": world_xform_samples(prim, xform_sample_times(prim, frames, span)),
        "focalLength": sampled_scalar(cam.GetFocalLengthAttr(), frames, span, t0),
        "horizontalAperture": number(cam.GetHorizontalApertureAttr().Get(at), where, "horizontalAperture"),
        "verticalAperture": number(cam.GetVerticalApertureAttr().Get(at), where, "verticalAperture"),
        "horizontalApertureOffset": number(cam.GetHorizontalApertureOffsetAttr().Get(at), where,
                                           "horizontalApertureOffset"),
        "verticalApertureOffset": number(cam.GetVerticalApertureOffsetAttr().Get(at), where,
                                         "verticalApertureOffset"),
        "clippingRange": numbers(cam.GetClippingRangeAttr().Get(at), 2, where, "clippingRange"),
        "projection": "perspective",
    }
    for key in ("horizontalAperture", "verticalAperture"):
        if not (math.isfinite(record[key]) and record[key] > 0):
            fail(prim.GetPath(), key, f"must be positive, got {record[key]}")
    if not all(math.isfinite(c) and c > 0 for c in record["clippingRange"]):
        fail(prim.GetPath(), "clippingRange", f"must be positive, got {record['clippingRange']}")
    for v in record["focalLength"]["values"]:
        if not (math.isfinite(v) and v > 0):
            fail(prim.GetPath(), "focalLength", f"must be positive, got {v}")
    return record


def warn_unsupported_lights(stage, source):
    """Every light but the dome (DistantLight, SphereLight, RectLight,
    DiskLight, CylinderLight, ...) is ignored, with a warning."""
    for prim in stage.Traverse():
        if prim.IsA(UsdLux.DomeLight) or not prim.HasAPI(UsdLux.LightAPI):
            continue
        if UsdGeom.Imageable(prim).ComputeVisibility() == UsdGeom.Tokens.invisible:
            continue
        warn(source, prim.GetPath(), "light",
             f"unsupported light type '{prim.GetTypeName()}' is ignored (fresco renders dome lighting only)")


def export_dome(stage, frames, span, t0, source):
    domes = [p for p in stage.Traverse() if p.IsA(UsdLux.DomeLight)]
    if not domes:
        fail("/", "domeLight", "the stage has no UsdLuxDomeLight (fresco renders dome lighting only)")
    if len(domes) > 1:
        warn(source, domes[1].GetPath(), "domeLight", f"{len(domes)} dome lights; using {domes[0].GetPath()}")
    prim = domes[0]
    dome = UsdLux.DomeLight(prim)
    record = {"path": str(prim.GetPath())}
    tex_attr = dome.GetTextureFileAttr()
    asset = tex_attr.Get() if tex_attr else None
    if asset is not None and asset.path:
        resolved = asset.resolvedPath
        if not resolved or not os.path.isfile(resolved):
            fail(prim.GetPath(), "inputs:texture:file", f"dome texture '{asset.path}' not found")
        fmt = dome.GetTextureFormatAttr().Get() or "automatic"
        if fmt not in ("latlong", "automatic"):
            fail(prim.GetPath(), "inputs:texture:format", f"unsupported format '{fmt}' (latlong only)")
        record["texture"] = resolved
    at = Usd.TimeCode(t0)
    # passed on as authored: the scene loader owns the valid ranges
    record["intensity"] = number(dome.GetIntensityAttr().Get(at), prim.GetPath(), "inputs:intensity")
    record["exposure"] = number(dome.GetExposureAttr().Get(at), prim.GetPath(), "inputs:exposure")
    record["color"] = numbers(dome.GetColorAttr().Get(at), 3, prim.GetPath(), "inputs:color")
    record["xform"] = world_xform_samples(prim, xform_sample_times(prim, frames, span))
    return record


# --------------------------------------------------------------------------


def renderable(prim):
    if not prim.IsA(UsdGeom.Mesh):
        return False
    img = UsdGeom.Imageable(prim)
    if img.ComputeVisibility() == UsdGeom.Tokens.invisible:
        return False
    return img.ComputePurpose() in (UsdGeom.Tokens.default_, UsdGeom.Tokens.render)


def prototype_roots(stage):
    """Prototype roots of every PointInstancer: drawn only as its instances."""
    roots = set()
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.PointInstancer):
            for target in UsdGeom.PointInstancer(prim).GetPrototypesRel().GetTargets():
                roots.add(target)
    return roots


def under(path, roots):
    return any(path.HasPrefix(r) for r in roots)


class PrimExporter:
    """Builds prim records, sharing meshes and materials between them."""

    def __init__(self, sidecar, frames, span, t0, source):
        self.sidecar, self.frames, self.span, self.t0, self.source = sidecar, frames, span, t0, source
        self.meshes, self.mesh_index, self.materials = [], {}, {}

    def record(self, prim):
        """A prim record without its path and xform, or None (no triangles)."""
        mesh = UsdGeom.Mesh(prim)
        exported = export_mesh(mesh, prim, self.sidecar, self.frames, self.span, self.t0, self.source)
        if exported is None:
            return None
        mesh_record, faces, deformation = exported
        key = json.dumps(mesh_record, sort_keys=True)
        if key not in self.mesh_index:
            self.mesh_index[key] = len(self.meshes)
            self.meshes.append(mesh_record)
        slots = []
        material = bound_material(prim)
        if material is not None:
            mpath = str(material.GetPath())
            if mpath not in self.materials:
                self.materials[mpath] = export_material(material, self.source)
            slots.append(mpath)
        tri_slots = subset_slots(mesh, prim, faces, slots, self.materials, self.source)
        record = {"mesh": self.mesh_index[key], "materials": slots}
        if tri_slots is not None and any(tri_slots):
            # subsets bound but no prim-level binding: slot 0 stays the default material
            record["triangleMaterials"] = self.sidecar.add("I", tri_slots, len(tri_slots))
        record["doubleSided"] = bool(mesh.GetDoubleSidedAttr().Get())
        if deformation is not None:
            record["deformation"] = deformation
        return record


def instancer_sample_times(instancer, frames, span):
    """The instancer's world-transform times, plus every frame if any of its
    per-instance attributes is time-sampled."""
    times = set(xform_sample_times(instancer.GetPrim(), frames, span))
    for attr in (instancer.GetPositionsAttr(), instancer.GetOrientationsAttr(), instancer.GetScalesAttr(),
                 instancer.GetProtoIndicesAttr(), instancer.GetVelocitiesAttr(),
                 instancer.GetAngularVelocitiesAttr(), instancer.GetInvisibleIdsAttr()):
        if attr and attr.GetNumTimeSamples() > 0:
            times.update(attr_sample_times(attr, frames, span))
    if len(times) > 1:
        times.update(frames)
    return sorted(times)


def export_instancer(prim, exporter, frames, span, source):
    """A PointInstancer's instances, each a prim per mesh of its prototype
    (sharing the prototype's mesh) with its own world transform samples
    (ComputeInstanceTransformsAtTime composed with the instancer's world
    transform), named INSTANCER[i]/PROTOTYPE-RELATIVE-PATH."""
    path = prim.GetPath()
    inst = UsdGeom.PointInstancer(prim)
    protos = list(inst.GetPrototypesRel().GetTargets())
    for k, target in enumerate(protos):
        if not prim.GetStage().GetPrimAtPath(target):
            fail(path, "prototypes", f"prototype {k} <{target}> does not exist")
    times = instancer_sample_times(inst, frames, span)
    per_time, indices = [], None
    for t in times:
        at = Usd.TimeCode(t)
        xforms = inst.ComputeInstanceTransformsAtTime(at, at)
        ids = list(inst.GetProtoIndicesAttr().Get(at) or [])
        mask = inst.ComputeMaskAtTime(at)
        if mask:
            ids = [i for i, keep in zip(ids, mask) if keep]
        if len(xforms) != len(ids):
            fail(path, "protoIndices", f"{len(ids)} protoIndices for {len(xforms)} instances at t={t:g} "
                 "(positions, orientations, scales and protoIndices must have one value per instance)")
        if indices is None:
            indices = ids
        elif ids != indices:
            fail(path, "protoIndices", f"the instances change at t={t:g} ({len(ids)} instances, "
                 f"{len(indices)} before): varying instance counts or prototypes are not supported")
        world = UsdGeom.XformCache(at).GetLocalToWorldTransform(prim)
        per_time.append([m * world for m in xforms])
    if not indices:
        return []
    for i, k in enumerate(indices):
        if k < 0 or k >= len(protos):
            fail(path, "protoIndices", f"index {k} of instance {i} is out of range ({len(protos)} prototypes)")
    # each prototype's meshes, with their transform relative to the prototype root
    proto_meshes = []
    for target in protos:
        root = prim.GetStage().GetPrimAtPath(target)
        entries = []
        predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
        for p in Usd.PrimRange(root, predicate):
            if p.IsA(UsdGeom.PointInstancer) and p != root:
                warn(source, p.GetPath(), "prototypes", "a PointInstancer inside a prototype is not expanded")
            if not renderable(p):
                continue
            record = exporter.record(p)
            if record is None:
                continue
            rel_name = str(p.GetPath().MakeRelativePath(root.GetPath().GetParentPath()))
            entries.append((p, record, rel_name))
        proto_meshes.append((root, entries))
    records = []
    for i, k in enumerate(indices):
        root, entries = proto_meshes[k]
        for p, record, rel_name in entries:
            matrices = []
            for t, xforms in zip(times, per_time):
                cache = UsdGeom.XformCache(Usd.TimeCode(t))
                local, _ = cache.ComputeRelativeTransform(p, root)
                matrices.append(matrix_list(local * xforms[i], path, f"instance {i} transform (t={t:g})"))
            out = {"path": f"{path}[{i}]/{rel_name}"}
            out.update(record)
            deformation = out.pop("deformation", None)
            if len(set(map(tuple, matrices))) == 1:
                # a static instance: one sample, at the time other static prims use
                j = times.index(frames[1]) if len(frames) > 1 and frames[1] in times else 0
                out["xform"] = {"times": [times[j]], "matrices": [matrices[j]]}
            else:
                out["xform"] = {"times": times, "matrices": matrices}
            if deformation is not None:
                out["deformation"] = deformation
            records.append(out)
    return records


def export_stage(stage, source, camera_path):
    frames, span = frame_times(stage)
    t0 = float(stage.GetStartTimeCode())
    sidecar = Sidecar()
    warn_unsupported_lights(stage, source)
    exporter = PrimExporter(sidecar, frames, span, t0, source)
    prims = []
    protos = prototype_roots(stage)
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    for prim in Usd.PrimRange(stage.GetPseudoRoot(), predicate):
        if under(prim.GetPath(), protos):
            continue  # drawn as the instances of its PointInstancer
        if prim.IsA(UsdGeom.PointInstancer):
            img = UsdGeom.Imageable(prim)
            if (img.ComputeVisibility() != UsdGeom.Tokens.invisible
                    and img.ComputePurpose() in (UsdGeom.Tokens.default_, UsdGeom.Tokens.render)):
                prims.extend(export_instancer(prim, exporter, frames, span, source))
            continue
        if not renderable(prim):
            continue
        record = exporter.record(prim)
        if record is None:
            continue
        out = {"path": str(prim.GetPath())}
        out.update(record)
        deformation = out.pop("deformation", None)
        out["xform"] = world_xform_samples(prim, xform_sample_times(prim, frames, span))
        if deformation is not None:
            out["deformation"] = deformation
        prims.append(out)
    meshes, materials = exporter.meshes, exporter.materials
    settings = stage_render_settings(stage)
    camera = chosen_camera(stage, camera_path, settings)
    warn_shutter(source, camera, settings, t0)
    scene = {
        "format": "fresco.scene",
        "version": 1,
        "source": source,
        "geometry": None,
        "stage": {
            "timeCodesPerSecond": number(stage.GetTimeCodesPerSecond(), "/", "timeCodesPerSecond"),
            "framesPerSecond": number(stage.GetFramesPerSecond(), "/", "framesPerSecond"),
            "startTimeCode": number(stage.GetStartTimeCode(), "/", "startTimeCode"),
            "endTimeCode": number(stage.GetEndTimeCode(), "/", "endTimeCode"),
            "upAxis": str(UsdGeom.GetStageUpAxis(stage)),
            "metersPerUnit": number(UsdGeom.GetStageMetersPerUnit(stage), "/", "metersPerUnit"),
        },
        "meshes": meshes,
        "materials": [materials[k] for k in sorted(materials)],
        "prims": prims,
        "camera": export_camera(camera, frames, span, t0),
        "domeLight": export_dome(stage, frames, span, t0, source),
    }
    if settings is not None:
        scene["renderSettings"] = export_render_settings(settings)
    if WARNINGS:
        scene["warnings"] = list(WARNINGS)
    return scene, sidecar


def check_composition(stage):
    """A reference, payload or sublayer that cannot be opened is an error
    naming the prim that introduces it and the asset path (usd-core only
    warns and composes the prim without it)."""
    for e in stage.GetCompositionErrors():
        text = " ".join(str(e).split())
        site = getattr(e, "rootSite", None)
        prim = str(site.path) if site is not None and site.path else "/"
        kind = re.search(r"for (reference|payload|sublayer)", text)
        field = {"reference": "references", "payload": "payload", "sublayer": "subLayers"}.get(
            kind.group(1) if kind else None, "composition")
        asset = re.search(r"@([^@]*)@", text)
        if asset and "Could not open asset" in text:
            fail(prim, field, f"cannot open asset '{asset.group(1)}' (does it exist?)")
        fail(prim, field, text)


def open_stage(source):
    """The stage with every payload loaded, or None; usd-core's own
    diagnostics on stderr are silenced while it opens (what goes wrong is
    reported by check_composition, one line per problem)."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            return Usd.Stage.Open(source, Usd.Stage.LoadAll)
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("shot", help="a .usda/.usdc/.usdz stage")
    parser.add_argument("-o", "--output", required=True, help="scene JSON to write (the .bin sidecar goes beside it)")
    parser.add_argument("--camera", help="camera prim path (default: the render settings' camera, else the first UsdGeomCamera)")
    parser.add_argument("--strict", action="store_true",
                        help="what would be a warning (an unsupported light, a subdivision surface, emission, an open shutter) is an error")
    args = parser.parse_args(argv)
    global STRICT
    STRICT = args.strict
    WARNINGS.clear()
    source = os.path.abspath(args.shot)
    if not os.path.isfile(source):
        print(f"{source}: /: file: no such file", file=sys.stderr)
        return 2
    try:
        stage = open_stage(source)
    except Tf.ErrorException as e:
        msg = " ".join(str(e).split())
        print(f"{source}: /: stage: usd-core cannot open it: {msg}", file=sys.stderr)
        return 2
    if stage is None:
        print(f"{source}: /: stage: usd-core cannot open it", file=sys.stderr)
        return 2
    try:
        check_composition(stage)
        scene, sidecar = export_stage(stage, source, args.camera)
    except ExportError as e:
        print(f"{source}: {e.prim}: {e.field}: {e.message}", file=sys.stderr)
        return 2
    except Exception as e:  # a value no check above foresaw: still one line, exit 2
        print(f"{source}: /: export: unexpected {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    out_json = os.path.abspath(args.output)
    stem, _ = os.path.splitext(out_json)
    out_bin = stem + ".bin"
    scene["geometry"] = os.path.basename(out_bin)
    os.makedirs(os.path.dirname(out_json), exist_ok=True)
    # write to temporary names, then rename: no partial scene is ever left behind
    with open(out_bin + ".tmp", "wb") as f:
        f.write(bytes(sidecar.data))
    with open(out_json + ".tmp", "w") as f:
        json.dump(scene, f, indent=1, allow_nan=False)
        f.write("\n")
    os.replace(out_bin + ".tmp", out_bin)
    os.replace(out_json + ".tmp", out_json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
