"""Seams of a chunked render: how far each warm-up K is from an uninterrupted one.

For every K it renders the shot with `fresco farm --chunk N --warmup K` (the
embedded local cluster) and compares each frame with one `fresco render` of
the whole range: whether every channel is bit-identical, and the RMSE of the
beauty (linear RGB) at chunk-boundary frames (the first frame of every chunk
but the first) against in-chunk frames (the others of those chunks; the first
chunk starts cold like the uninterrupted render and always matches). Prints
a Markdown table.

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
    flags = ["--frames", a.frames, "--res", a.res, "--mode", a.mode, "--seed", a.seed,
             "--quiet", "--no-preview"]
    boundaries = set(range(first + a.chunk, last + 1, a.chunk))
    in_chunk = set(range(first + a.chunk, last + 1)) - boundaries
    print(f"{a.shot}, frames {a.frames} in chunks of {a.chunk}, {a.res}, {a.mode}\n")
    print("| warm-up K | frames bit-identical | boundary frames RMSE (mean / max) | in-chunk frames RMSE (mean / max) |")
    print("|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        full = os.path.join(tmp, "full.####.exr")
        fresco(a.fresco, "render", a.shot, *flags, "--threads", "1", "-o", full)
        reference = {f: channels(full.replace("####", f"{f:04d}")) for f in range(first, last + 1)}
        for k in (int(x) for x in a.warmups.split(",")):
            out = os.path.join(tmp, f"k{k}", "s.####.exr")
            fresco(a.fresco, "farm", a.shot, *flags, "--chunk", str(a.chunk), "--warmup", str(k),
                   "-o", out)
            same, errors = 0, {}
            for f in range(first, last + 1):
                img = channels(out.replace("####", f"{f:04d}"))
                same += identical(img, reference[f])
                errors[f] = rgb_rmse(img, reference[f])

            def stat(frames):
                e = [errors[f] for f in frames]
                return f"{np.mean(e):.5f} / {max(e):.5f}" if e else "-"

            print(f"| {k} | {same}/{last - first + 1} | {stat(boundaries)} | {stat(in_chunk)} |", flush=True)


if __name__ == "__main__":
    main()
