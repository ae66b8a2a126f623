#!/usr/bin/env python3
"""Write fresco's lat-long environment maps and the checker texture.

    .venv/bin/python tools/make_envmaps.py

Outputs (relative to the repository root; deterministic, same bytes every run):

  fixtures/envmaps/sky_lamps.exr  512x256  sky + ground + 3 tiny, very bright lamps
  fixtures/envmaps/sky_soft.exr   256x128  the same sky and ground, no lamps
  fixtures/envmaps/constant.exr    64x32   constant (1, 1, 1)
  fixtures/textures/checker.png   256x256  8x8 checks, 8-bit sRGB

EXR files: scanline, RGB half float, ZIP compression (OpenEXR python module).

Lat-long convention (USD dome light, the one fresco uses)
---------------------------------------------------------
A unit direction d = (x, y, z) in the dome light's local space (Y up) maps to

    u = 0.5 + atan2(-x, z) / (2*pi)      column, left to right, in [0, 1)
    v = acos(y) / pi                     row, TOP to bottom, in [0, 1]

so image row 0 is the +Y pole, the bottom row is -Y, the centre column
(u = 0.5) faces +Z, u = 0.25 faces +X, u = 0.75 faces -X and the left/right
edges (u = 0 or 1) face -Z. Texel (i, j) (column i, row j) has its centre at
u = (i + 0.5) / W, v = (j + 0.5) / H. The inverse, used here to evaluate the
sky at texel centres, is

    theta = v * pi,  phi = (u - 0.5) * 2 * pi
    d = (-sin(theta) * sin(phi),  cos(theta),  sin(theta) * cos(phi)).

Lamps are placed by (elevation, azimuth), azimuth measured from +Z towards +X:

    d = (cos(el) * sin(az),  sin(el),  cos(el) * cos(az))   ->   u = 0.5 - az / (2*pi)

The directions point FROM the scene TOWARDS the lamp (the light travels along
-d). The directions printed are in the dome's local space; a dome light's
xform (e.g. helico.usda rotates its dome about +Y) rotates them into the world.

Sky model (a function of d.y only, so rotating the dome about +Y changes
nothing but the lamps):
  above the horizon   sky(y) = horizon + (zenith - horizon) * (1 - exp(-3 y)) / (1 - exp(-3))
                      zenith = (0.35, 0.5, 0.9), horizon = (0.9, 0.9, 1.0)
  below the horizon   ground = (0.08, 0.07, 0.06)
  blend               smoothstep(-0.04, 0.04, y) between ground and sky(max(y, 0))
                      (a band of about +-2.3 degrees around the horizon)

Lamps (sky_lamps.exr only): discs that are round ON THE SPHERE, angular radius
LAMP_RADIUS = 2.5 texel heights = 2.5 * pi / 256 rad (about 1.76 degrees; in
the image they are 5 rows tall and 5 / cos(el) columns wide), warm white
colour LAMP_COLOR times the radiance below, replacing the sky inside the disc.
Edges are anti-aliased by 8x8 supersampling of the disc coverage per texel.
"""

import math
import os
import struct
import sys
import zlib

import numpy as np
import OpenEXR

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENV_DIR = os.path.join(ROOT, "fixtures", "envmaps")
TEX_DIR = os.path.join(ROOT, "fixtures", "textures")

ZENITH = np.array([0.35, 0.5, 0.9])
HORIZON = np.array([0.9, 0.9, 1.0])
GROUND = np.array([0.08, 0.07, 0.06])

LAMP_COLOR = np.array([1.0, 0.9, 0.75])  # warm white
LAMP_RADIUS = 2.5 * math.pi / 256.0  # radians (2.5 texel heights of the 512x256 map)
# (name, elevation deg, azimuth deg from +Z towards +X, radiance scale)
LAMPS = [
    ("lamp60", 60.0, 30.0, 1200.0),
    ("lamp35", 35.0, 150.0, 900.0),
    ("lamp20", 20.0, 260.0, 600.0),
]
SUPERSAMPLE = 8


def lamp_direction(el_deg, az_deg):
    el, az = math.radians(el_deg), math.radians(az_deg)
    return np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])


def uv_to_dir(u, v):
    """Lat-long (u, v) arrays -> unit direction arrays (x, y, z)."""
    theta = v * math.pi
    phi = (u - 0.5) * 2.0 * math.pi
    st = np.sin(theta)
    return -st * np.sin(phi), np.cos(theta), st * np.cos(phi)


def dir_to_uv(d):
    x, y, z = d
    return 0.5 + math.atan2(-x, z) / (2.0 * math.pi), math.acos(max(-1.0, min(1.0, y))) / math.pi


def smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def sky(y):
    """Sky/ground radiance for direction y component (array) -> (..., 3)."""
    ya = np.maximum(y, 0.0)[..., None]
    s = (1.0 - np.exp(-3.0 * ya)) / (1.0 - math.exp(-3.0))
    above = HORIZON + (ZENITH - HORIZON) * s
    w = smoothstep(-0.04, 0.04, y)[..., None]
    return GROUND * (1.0 - w) + above * w


# Texel grids: texel (i, j) covers u in [(i + shift) / W, (i + 1 + shift) / W]
# and v in [(j + shift) / denom, (j + 1 + shift) / denom], (shift, denom(H)).
# USD (fresco): centres at ((i + 0.5) / W, (j + 0.5) / H). Mitsuba 3's envmap
# (src/emitters/envmap.cpp, eval: uv.x -= 0.5 / W, then uv * (W, H - 1) over
# the map plus one wrap-around column): columns alike, at u = (i + 0.5) / W,
# but row j at v = j / (H - 1), poles on the first and last rows (only for the
# cross-check, which renders the same analytic map on each renderer's grid).
GRIDS = {
    "usd": (0.0, 0.0, lambda h: h),
    "mitsuba": (0.0, -0.5, lambda h: h - 1),
}


def sky_image(width, height, grid="usd"):
    su, sv, denom = GRIDS[grid]
    u = (np.arange(width) + 0.5 + su) / width
    v = (np.arange(height) + 0.5 + sv) / denom(height)
    uu, vv = np.meshgrid(u, v)
    _, y, _ = uv_to_dir(uu, vv)
    return sky(y)


def add_lamp(img, d, radiance, grid="usd"):
    """Replace the sky by the lamp inside the disc, with supersampled coverage."""
    height, width, _ = img.shape
    su, sv, denom = GRIDS[grid]
    rows_per_v = denom(height)
    d = d / np.linalg.norm(d)
    _, v0 = dir_to_uv(d)
    cos_r = math.cos(LAMP_RADIUS)
    # rows that can touch the disc (the lamps are far from the poles)
    j0 = max(0, int(math.floor((v0 - LAMP_RADIUS / math.pi) * rows_per_v - sv)) - 1)
    j1 = min(height, int(math.ceil((v0 + LAMP_RADIUS / math.pi) * rows_per_v - sv)) + 1)
    n = SUPERSAMPLE
    sub = (np.arange(n) + 0.5) / n
    rows = np.arange(j0, j1)
    cols = np.arange(width)
    # sample positions: (rows, cols, n, n)
    vs = (rows[:, None, None, None] + sub[None, None, :, None] + sv) / rows_per_v
    us = (cols[None, :, None, None] + sub[None, None, None, :] + su) / width
    vs, us = np.broadcast_arrays(vs, us)
    x, y, z = uv_to_dir(us, vs)
    inside = (x * d[0] + y * d[1] + z * d[2]) >= cos_r
    cover = inside.mean(axis=(2, 3))[..., None]
    lamp = LAMP_COLOR * radiance
    img[j0:j1] = img[j0:j1] * (1.0 - cover) + lamp * cover
    return int(np.count_nonzero(cover))


def write_exr(path, rgb):
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    channels = {"RGB": np.ascontiguousarray(rgb.astype(np.float16))}
    with OpenEXR.File(header, channels) as f:
        f.write(path)


def srgb_encode(linear):
    c = np.clip(linear, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)


def write_png_rgb8(path, pixels):
    """pixels: (H, W, 3) uint8. Plain zlib/struct PNG with an sRGB chunk."""
    height, width, _ = pixels.shape

    def chunk(tag, data):
        return (struct.pack(">I", len(data)) + tag + data
                + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))

    raw = b"".join(b"\x00" + pixels[j].tobytes() for j in range(height))
    png = b"\x89PNG\r\n\x1a\n"
    png += chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
    png += chunk(b"sRGB", b"\x00")  # perceptual rendering intent: data is sRGB-encoded
    png += chunk(b"IDAT", zlib.compress(raw, 9))
    png += chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def checker(size=256, checks=8, light=0.8, dark=0.2):
    """Linear reflectance light/dark, sRGB-encoded; the top-left check is light."""
    cell = size // checks
    idx = np.arange(size) // cell
    parity = (idx[:, None] + idx[None, :]) % 2
    lin = np.where(parity == 0, light, dark)
    enc = np.round(srgb_encode(lin) * 255.0).astype(np.uint8)
    return np.repeat(enc[..., None], 3, axis=2), enc


def report(path):
    print(f"  {os.path.relpath(path, ROOT)}  {os.path.getsize(path)} bytes")


def sky_lamps_image(grid="usd"):
    """sky_lamps.exr's texels on `grid`, and what each lamp touched."""
    img = sky_image(512, 256, grid)
    lamp_info = []
    for name, el, az, radiance in LAMPS:
        d = lamp_direction(el, az)
        texels = add_lamp(img, d, radiance, grid)
        u, v = dir_to_uv(d)
        lamp_info.append((name, el, az, radiance, d, u, v, texels))
    return img, lamp_info


# The analytic maps by file name, on a given grid (for tools/mitsuba_check.py).
ANALYTIC = {
    "sky_lamps.exr": lambda grid: sky_lamps_image(grid)[0],
    "sky_soft.exr": lambda grid: sky_image(256, 128, grid),
    "constant.exr": lambda grid: np.ones((32, 64, 3)),
}


def main():
    os.makedirs(ENV_DIR, exist_ok=True)
    os.makedirs(TEX_DIR, exist_ok=True)
    print("wrote:")

    img, lamp_info = sky_lamps_image()
    path = os.path.join(ENV_DIR, "sky_lamps.exr")
    write_exr(path, img)
    report(path)

    path = os.path.join(ENV_DIR, "sky_soft.exr")
    write_exr(path, sky_image(256, 128))
    report(path)

    path = os.path.join(ENV_DIR, "constant.exr")
    write_exr(path, np.ones((32, 64, 3)))
    report(path)

    path = os.path.join(TEX_DIR, "checker.png")
    pixels, enc = checker()
    write_png_rgb8(path, pixels)
    report(path)

    solid_angle = 2.0 * math.pi * (1.0 - math.cos(LAMP_RADIUS))
    print(f"lamps in sky_lamps.exr (dome-local directions towards the lamp; "
          f"angular radius {math.degrees(LAMP_RADIUS):.3f} deg, solid angle {solid_angle:.4e} sr):")
    for name, el, az, radiance, d, u, v, texels in lamp_info:
        rgb = LAMP_COLOR * radiance
        print(f"  {name}: elevation {el:g} deg, azimuth {az:g} deg (+Z towards +X), "
              f"dir ({d[0]:+.6f}, {d[1]:+.6f}, {d[2]:+.6f}), texel centre u={u:.4f} v={v:.4f} "
              f"(col {u * 512:.1f}, row {v * 256:.1f}), {texels} texels touched, "
              f"radiance ({rgb[0]:g}, {rgb[1]:g}, {rgb[2]:g}), "
              f"irradiance at normal incidence ~{radiance * solid_angle * LAMP_COLOR.mean():.2f}")
    print(f"checker.png: light {int(enc.max())}/255 (0.8 linear), dark {int(enc.min())}/255 (0.2 linear)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
