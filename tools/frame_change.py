#!/usr/bin/env python3
"""How much of a shot changes from frame to frame (docs/performance.md,
"Per-frame cost of `cached` against `adaptive`"): converged `mis` frames,
and per pair of consecutive frames the share of the shadeable pixels (those
with an object) whose mean radiance changes by more than a fraction t of
max(L_a, L_b) + 0.05 (the 0.05 keeps the noise of near-black pixels out).

    .venv/bin/python tools/frame_change.py OUT_DIR [--shots helico killeroo glossy]
        [--frames 6-8] [--res 256x144] [--spp 512]

Renders with `target/release/fresco` (seed 3) what OUT_DIR does not hold
yet, and prints a markdown table. Needs the usd-core venv's OpenEXR.

With `--points RUN_DIR` (one shot: a `cached` render of the same frames,
files `f.####.exr` with the `shaded` and `discard` AOVs) it also prints, per
frame after the first, where that render shaded new points: inside the
pixels that change by more than 0.05 (grown by one pixel) or elsewhere, and
for those elsewhere the discard reason of the entry that left the pixel
(none: a point the density or the refinement asked for).
"""
import argparse
import os
import subprocess
import sys

import numpy as np
import OpenEXR

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FRESCO = os.path.join(ROOT, "target", "release", "fresco")
THRESHOLDS = (0.05, 0.1, 0.2, 0.4)
# the `discard` AOV's values, in `cache::DiscardReason` order
REASONS = ("none", "off_screen", "z_test", "b_x", "b_theta", "b_t", "occlusion", "key_light")


def grown(mask):
    """`mask` with every pixel's 3x3 neighbourhood."""
    out = mask.copy()
    padded = np.pad(mask, 1)
    h, w = mask.shape
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            out |= padded[dy:dy + h, dx:dx + w]
    return out


def where_points_went(run, frame, changed):
    """A row of where `run`'s frame `frame` shaded new points."""
    aovs = OpenEXR.File(os.path.join(run, f"f.{frame:04d}.exr")).channels()
    fresh = aovs["shaded"].pixels == 1
    elsewhere = fresh & ~grown(changed)
    reasons = aovs["discard"].pixels[elsewhere].round().astype(int)
    counts = ", ".join(f"{REASONS[r]} {n}" for r, n in zip(*np.unique(reasons, return_counts=True)))
    return f"| {frame} | {fresh.sum()} | {(fresh & ~elsewhere).sum()} | {elsewhere.sum()} | {counts} |"


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--shots", nargs="+", default=["helico", "killeroo", "glossy"])
    p.add_argument("--frames", default="6-8")
    p.add_argument("--res", default="256x144")
    p.add_argument("--spp", default="512")
    p.add_argument("--points", help="a `cached` render of the same frames (one shot)")
    a = p.parse_args()
    if a.points and len(a.shots) != 1:
        p.error("--points needs one shot")
    rows = []
    first, last = (int(x) for x in a.frames.split("-"))
    os.makedirs(a.out, exist_ok=True)
    print("| shot | frames | " + " | ".join(f"t = {t:g}" for t in THRESHOLDS) + " |")
    print("|---|---|" + "---:|" * len(THRESHOLDS))
    for shot in a.shots:
        path = lambda f: os.path.join(a.out, f"{shot}.{f:04d}.exr")
        if not all(os.path.exists(path(f)) for f in range(first, last + 1)):
            subprocess.run([FRESCO, "render", os.path.join(ROOT, "fixtures", "shots", shot + ".usda"),
                            "--mode", "mis", "--spp", a.spp, "--seed", "3", "--frames", a.frames,
                            "--res", a.res, "-o", os.path.join(a.out, shot + ".####.exr"),
                            "--quiet", "--no-preview"], check=True)
        frames = [OpenEXR.File(path(f)).channels() for f in range(first, last + 1)]
        shadeable = frames[0]["objectId"].pixels >= 0
        for k in range(len(frames) - 1):
            la = frames[k]["RGB"].pixels.astype(np.float64).mean(axis=2)
            lb = frames[k + 1]["RGB"].pixels.astype(np.float64).mean(axis=2)
            change = np.abs(la - lb) / (np.maximum(la, lb) + 0.05)
            shares = [(change[shadeable] > t).mean() for t in THRESHOLDS]
            print(f"| {shot} | {first + k} -> {first + k + 1} | "
                  + " | ".join(f"{s:.3f}" for s in shares) + " |")
            if a.points:
                rows.append(where_points_went(a.points, first + k + 1, change > THRESHOLDS[0]))
    if rows:
        print("\n| frame | new points | where it changes | elsewhere | elsewhere, by the discard before them |")
        print("|---:|---:|---:|---:|---|")
        print("\n".join(rows))


if __name__ == "__main__":
    sys.exit(main())
