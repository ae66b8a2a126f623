"""Seams of a chunked render: how far each warm-up K is from an uninterrupted one.

For every K it renders the shot with `fresco farm --chunk N --warmup K` (the
embedded local cluster) and compares each frame with one `fresco render` of
the whole range: whether every channel is bit-identical, and the RMSE of the
beauty (linear RGB). Chunks whose warm-up reaches back to the range's first
frame (the first chunk, and any chunk with K >= its distance from the start)
see the frames an uninterrupted render saw and are counted apart; for the
others the table gives the RMSE at their first frame (the seam) and at their
other frames. The last row is the same render with the next seed, the size of
the noise the seams are to be read against. Prints a Markdown table.

    .venv/bin/python farm/seams.py fixtures/shots/helico.usda --frames 1-24 \
        --chunk 6 --warmups 0,1,2,4,8 --res 64x36
"""

import argparse
import math
import os
import subprocess
import sys
import tempfile

import numpy as np
import OpenEXR

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def channels(path):
    with OpenEXR.File(path, separate_channels=True) as f:
        return {name: np.array(c.pixels) for name, c in f.channels().items()}


def rgb_rmse(a, b):
    d = [(a[c].astype(np.float64) - b[c].astype(np.float64)) ** 2 for c in "RGB"]
    return math.sqrt(float(np.mean(d)))


def identical(a, b):
    return a.keys() == b.keys() and all(
        a[n].dtype == b[n].dtype and a[n].tobytes() == b[n].tobytes() for n in a
    )


def fresco(binary, *args):
    done = subprocess.run([binary, *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        sys.exit(f"fresco farm: error: seams: {' '.join(args[:2])} failed: {done.stderr.strip()}")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("shot")
    p.add_argument("--frames", default="1-24", help="one range A-B")
    p.add_argument("--chunk", type=int, default=6)
    p.add_argument("--warmups", default="0,1,2,4,8")
    p.add_argument("--res", default="64x36")
    p.add_argument("--mode", default="cached")
    p.add_argument("--seed", default="0")
    p.add_argument("--fresco", default=os.path.join(REPO, "target/release/fresco"))
    a = p.parse_args()
    first, last = (int(x) for x in a.frames.split("-"))
    flags = ["--frames", a.frames, "--res", a.res, "--mode", a.mode, "--quiet", "--no-preview"]
    chunk_starts = range(first, last + 1, a.chunk)
    all_frames = range(first, last + 1)
    print(f"{a.shot}, frames {a.frames} in chunks of {a.chunk}, {a.res}, {a.mode}\n")
    print("| warm-up K | frames bit-identical | of which in chunks warmed from the start | "
          "seam frames RMSE (mean / max) | other frames RMSE (mean / max) |")
    print("|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        def render(name, seed):
            pattern = os.path.join(tmp, name + ".####.exr")
            fresco(a.fresco, "render", a.shot, *flags, "--seed", seed, "--threads", "1", "-o", pattern)
            return {f: channels(pattern.replace("####", f"{f:04d}")) for f in all_frames}

        reference = render("full", a.seed)

        def row(label, images, warmup):
            # a chunk is warmed from the start when its warm-up reaches the range's first frame
            cold = [c for c in chunk_starts if warmup is None or min(warmup, c - first) < c - first]
            seams = set(cold)
            others = {f for c in cold for f in range(c + 1, min(c + a.chunk, last + 1))}
            warm = set(all_frames) - seams - others
            errors = {f: rgb_rmse(images[f], reference[f]) for f in all_frames}
            same = {f for f in all_frames if identical(images[f], reference[f])}

            def stat(frames):
                e = [errors[f] for f in frames]
                return f"{np.mean(e):.5f} / {max(e):.5f}" if e else "-"

            print(f"| {label} | {len(same)}/{len(all_frames)} | {len(same & warm)}/{len(warm)} | "
                  f"{stat(seams)} | {stat(others)} |", flush=True)

        for k in (int(x) for x in a.warmups.split(",")):
            out = os.path.join(tmp, f"k{k}", "s.####.exr")
            fresco(a.fresco, "farm", a.shot, *flags, "--seed", a.seed, "--chunk", str(a.chunk),
                   "--warmup", str(k), "-o", out)
            row(str(k), {f: channels(out.replace("####", f"{f:04d}")) for f in all_frames}, k)
        row(f"uninterrupted, seed {int(a.seed) + 1}", render("noise", str(int(a.seed) + 1)), None)


if __name__ == "__main__":
    main()
