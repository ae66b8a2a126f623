#!/usr/bin/env python3
"""Where a frame's time goes, by category: `perf record` with DWARF call
graphs (the release build keeps no frame pointers) of one `fresco render`,
each sample of the render put in the first category that any frame of its
stack falls into, leaf first (so a libm `sincosf` counts where it was
called from). Samples outside the render (scene loading, the USD export)
are left out (the frames listed in `OUTSIDE`).

    python3 tools/frame_profile.py [--bin target/release/fresco] [--freq 499] \
        -- fixtures/shots/helico.usda --mode mis --spp 64 --frames 1 --res 256x144

prints a Markdown table of the categories' shares and CPU seconds (a
sample stands for 1 / freq seconds of one core). Needs `perf` (Debian's
`linux-perf`: `apt-get install linux-perf`; the bootstrap installs only what
rendering and the tests need).
"""

import argparse
import collections
import os
import subprocess
import sys
import tempfile

# (category, substrings of a frame's symbol or library); the first match of
# the leaf-most matching frame wins
CATEGORIES = [
    ("allocation", ["malloc", "free", "realloc", "alloc::alloc", "__rust_alloc", "__rust_dealloc"]),
    ("MIS weights", ["integrate::power_heuristic"]),
    ("sample generation", ["math::sampler", "SampleStream", "StreamDimensions"]),
    ("texture lookups", ["fresco::texture", "World::texture"]),
    ("environment sampling, eval, pdf", ["light::envmap", "light::distribution"]),
    ("BSDF eval, sample, pdf", ["fresco::material"]),
    ("tracing (Embree, hit to surface)", ["libembree", "fresco::trace", "World::intersect", "World::surface", "World::occluded"]),
    ("camera rays", ["fresco::camera"]),
    ("sparse-mode stages (frequency analysis, G-buffer, filter, cache)", [
        "fresco::frequency", "fresco::reconstruct", "render::refine", "render::sparse",
        "fresco::cache", "fresco::sampling", "render::coverage", "shading::gbuffer",
        "light::bandwidth",
    ]),
    ("pixel loop, batches, estimator bookkeeping", ["fresco::integrate", "fresco::render", "fresco::shading"]),
]

# frames of work outside the render: the dynamic loader, the command line,
# scene loading (the USD export's Python, the environment's tables) and the
# outputs' writers
OUTSIDE = [
    "ld-linux", "_dl_", "clap_builder", "libpython", "libusd", "scene::import",
    "Scene::load", "World::new", "EnvMap::load", "EnvBandwidth::new",
    "fresco::output", "exr::", "miniz_oxide", "png::",
]


def classify(stack):
    for frame in stack:
        for name, keys in CATEGORIES:
            if any(k in frame for k in keys):
                return name
    return "other"


def samples(script_text):
    """(comm, [frames leaf first]) per sample of `perf script` output."""
    comm, stack = None, []
    for line in script_text.splitlines():
        if not line.strip():
            if comm is not None:
                yield comm, stack
            comm, stack = None, []
        elif not line[0].isspace():
            comm, stack = line.split()[0], []
        else:
            stack.append(line.strip())
    if comm is not None:
        yield comm, stack


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bin", default="target/release/fresco")
    ap.add_argument("--freq", type=int, default=499)
    ap.add_argument("render_args", nargs=argparse.REMAINDER)
    a = ap.parse_args()
    args = [x for x in a.render_args if x != "--"]
    if not args:
        ap.error("give the render's arguments after --")
    with tempfile.TemporaryDirectory() as tmp:
        data = os.path.join(tmp, "perf.data")
        out = os.path.join(tmp, "frame.####.exr")
        subprocess.run(
            ["perf", "record", "-q", "-F", str(a.freq), "--call-graph", "dwarf,16384",
             "-o", data, a.bin, "render", *args, "-o", out, "--quiet", "--no-preview"],
            check=True, stdout=subprocess.DEVNULL)
        text = subprocess.run(["perf", "script", "-i", data], check=True,
                              capture_output=True, text=True).stdout
    counts = collections.Counter()
    for comm, stack in samples(text):
        if any(k in f for f in stack for k in OUTSIDE):
            continue
        counts[classify(stack)] += 1
    total = sum(counts.values())
    if total == 0:
        sys.exit("no samples of the render (is perf allowed to record? see perf_event_paranoid)")
    # a sample stands for 1 / freq seconds of one core
    print(f"{total} samples of the render, {total / a.freq:.2f} CPU s\n")
    print("| where | share | CPU s |")
    print("|---|---:|---:|")
    for name, _ in CATEGORIES + [("other", [])]:
        if counts[name]:
            print(f"| {name} | {100.0 * counts[name] / total:.1f} % | {counts[name] / a.freq:.3f} |")


if __name__ == "__main__":
    main()
