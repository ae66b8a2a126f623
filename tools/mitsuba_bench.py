#!/usr/bin/env python3
"""Time Mitsuba 3's `direct` integrator over a samples-per-pixel ladder (for `fresco bench`).

    .venv-mitsuba/bin/python tools/mitsuba_bench.py --variant scalar_rgb \
        --scene multijitter=DIR/scene_multijitter/scene.xml \
        --scene independent=DIR/scene_independent/scene.xml \
        --spp 1,2,4,8,16,32,64 --repeats 3 --threads 2 -o DIR/runs

One variant per process (`fresco bench` runs the script once per variant, so a
variant that fails to load or crashes costs only its own results). Each
`--scene SAMPLER=XML` is a scene written by `fresco mitsuba` (or the bench)
with that sampler plugin. For each scene: load it (timed: `load_seconds`,
Mitsuba builds its BVH here), render once untimed at the first spp of the
ladder and report that render's time as `first_render_seconds` (for
`llvm_ad_rgb` this is where Dr.Jit compiles the kernels; its kernel cache on
disk can make it fast on later runs), then for every spp render `--repeats`
times with `mi.render(scene, spp=N, seed=0)`, timing each call; for LLVM
variants the time includes `dr.eval` and `dr.sync_thread` of the image, so
that all the work is done when the clock stops, and every spp after the
first is rendered once untimed before its repeats (`warmup_seconds`: Dr.Jit
compiles new kernels for some sample counts, e.g. every `multijitter` grid),
so that the timed renders measure rendering, not compilation. The first repeat's image is
written as EXR (outside the timing). `spp_actual` is the sampler's sample
count after the render (`multijitter` rounds some counts up to a grid).

With `--serve` (one `--scene`, no `--spp` or `-o`) the script loads the
scene and answers on stdin/stdout instead, so that `fresco bench` can time
Mitsuba and fresco in alternation within one run: it prints `ready
LOAD_SECONDS` once loaded, then for each line `SPP` it reads renders once at
that spp and prints the render's seconds (timed as above; the caller sends
an untimed warm-up first); `error MESSAGE` on failure. EOF ends it.

Writes `OUT/results_VARIANT.json`:
  {"variant", "available", "error", "threads", "mitsuba_version",
   "scenes": {SAMPLER: {"load_seconds", "first_render_seconds"}},
   "runs": [{"sampler", "spp", "spp_actual", "seconds": [...], "warmup_seconds", "exr"}]}
Exit code 0 when the file was written (a variant that does not load is
recorded with "available": false), 2 on bad arguments.
"""
import argparse
import json
import os
import sys
import time


def log(msg):
    print(f"mitsuba_bench: {msg}", file=sys.stderr, flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--variant", required=True)
    ap.add_argument("--scene", action="append", required=True, help="SAMPLER=path/to/scene.xml")
    ap.add_argument("--spp", help="comma-separated ladder, e.g. 1,2,4,8")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--threads", type=int, default=0, help="worker threads (0: Mitsuba's default)")
    ap.add_argument("-o", "--output")
    ap.add_argument("--serve", action="store_true", help="render the spp read from stdin, one line each")
    args = ap.parse_args()
    if args.serve:
        if len(args.scene) != 1 or "=" not in args.scene[0]:
            ap.error("--serve takes one --scene SAMPLER=XML")
        return serve(args.variant, args.scene[0].split("=", 1)[1], args.threads)
    if not args.spp or not args.output:
        ap.error("--spp and -o are required without --serve")
    try:
        ladder = [int(s) for s in args.spp.split(",") if s]
        scenes = [tuple(s.split("=", 1)) for s in args.scene]
        assert ladder and all(n > 0 for n in ladder) and all(len(s) == 2 for s in scenes)
    except Exception:
        ap.error("--spp must be positive integers and --scene SAMPLER=XML")
    os.makedirs(args.output, exist_ok=True)
    result = {"variant": args.variant, "available": False, "error": None, "threads": None,
              "mitsuba_version": None, "scenes": {}, "runs": []}
    out_json = os.path.join(args.output, f"results_{args.variant}.json")

    def save():
        tmp = out_json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(result, f, indent=1)
        os.replace(tmp, out_json)

    try:
        import drjit as dr
        import mitsuba as mi
        if args.threads > 0:
            dr.set_thread_count(args.threads)
        mi.set_variant(args.variant)
        mi.set_log_level(mi.LogLevel.Warn)
        result["mitsuba_version"] = mi.__version__
        result["threads"] = dr.thread_count()
    except Exception as e:  # e.g. llvm_ad_rgb without a usable libLLVM
        result["error"] = (str(e).strip().splitlines() or [type(e).__name__])[0]
        log(f"{args.variant}: not available: {result['error']}")
        save()
        return 0
    llvm = args.variant.startswith("llvm") or args.variant.startswith("cuda")

    def render(scene, spp):
        img = mi.render(scene, spp=spp, seed=0)
        if llvm:
            dr.eval(img)
            dr.sync_thread()
        return img

    for sampler, xml in scenes:
        try:
            t = time.perf_counter()
            scene = mi.load_file(xml)
            load = time.perf_counter() - t
            t = time.perf_counter()
            render(scene, ladder[0])
            first = time.perf_counter() - t
        except Exception as e:
            result["error"] = f"{sampler}: " + (str(e).strip().splitlines() or [type(e).__name__])[0]
            log(f"{args.variant} {sampler}: failed: {result['error']}")
            save()
            return 0
        result["available"] = True
        result["scenes"][sampler] = {"load_seconds": load, "first_render_seconds": first}
        log(f"{args.variant} {sampler}: loaded in {load:.2f} s, first render (untimed warm-up) {first:.2f} s")
        for spp in ladder:
            seconds = []
            warmup = None
            path = os.path.join(args.output, f"{args.variant}_{sampler}_spp{spp:04d}.exr")
            if llvm and spp != ladder[0]:
                # Dr.Jit bakes some sampler constants into the kernel: a new
                # spp may compile new kernels; compile them untimed
                t = time.perf_counter()
                render(scene, spp)
                warmup = time.perf_counter() - t
            for r in range(max(1, args.repeats)):
                t = time.perf_counter()
                img = render(scene, spp)
                seconds.append(time.perf_counter() - t)
                if r == 0:
                    mi.Bitmap(img).write(path)
            try:
                actual = int(scene.sensors()[0].sampler().sample_count())
            except Exception:
                actual = None
            seconds_sorted = sorted(seconds)
            log(f"{args.variant} {sampler} spp {spp}: {seconds_sorted[len(seconds) // 2]:.4f} s (median of {len(seconds)})")
            result["runs"].append({"sampler": sampler, "spp": spp, "spp_actual": actual,
                                   "seconds": seconds, "warmup_seconds": warmup, "exr": path})
            save()
    save()
    return 0


def serve(variant, xml, threads):
    """The `--serve` loop (see the module doc)."""
    def reply(line):
        print(line, flush=True)

    try:
        import drjit as dr
        import mitsuba as mi
        if threads > 0:
            dr.set_thread_count(threads)
        mi.set_variant(variant)
        mi.set_log_level(mi.LogLevel.Warn)
        t = time.perf_counter()
        scene = mi.load_file(xml)
        reply(f"ready {time.perf_counter() - t}")
    except Exception as e:
        reply("error " + (str(e).strip().splitlines() or [type(e).__name__])[0])
        return 0
    llvm = variant.startswith("llvm") or variant.startswith("cuda")
    for line in sys.stdin:
        try:
            spp = int(line)
            assert spp > 0
            t = time.perf_counter()
            img = mi.render(scene, spp=spp, seed=0)
            if llvm:
                dr.eval(img)
                dr.sync_thread()
            reply(f"{time.perf_counter() - t}")
        except Exception as e:
            reply("error " + (str(e).strip().splitlines() or [type(e).__name__])[0])
            return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
