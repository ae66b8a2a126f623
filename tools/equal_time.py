#!/usr/bin/env python3
"""Equal time against `mis` on still frames (docs/performance.md, "Equal
time against `mis`"): per shot and size, `adaptive` at several qualities
and `mis` at several spp, each against a `mis` reference, and for every
`adaptive` run the errors `mis` reaches in the same CPU seconds (its ladder
interpolated log-log).

    python3 tools/equal_time.py OUT_DIR [--res 256x144 640x360]
        [--shots helico car killeroo glossy] [--frame glossy=4]
        [--quality 0.5 1 2 4 8] [--spp 4 16 64 256] [--ref-spp 1024]
        [--bin target/release/fresco] [--tolerance-exponent E]

Renders what OUT_DIR does not hold yet (so a rerun only prints), with
`--bin` (default `target/release/fresco`; build it first), and prints two
markdown tables:
the runs with their ratios to `mis`, and linear RMSE's fall per 4x of
budget. Cost is the stats' `seconds.cpu` (all threads). With
`--tolerance-exponent E`, `adaptive` at quality q runs with
`--refine-tolerance 0.02 / q^E` (without it, `--quality`'s own schedule:
E = 1 up to q = 1, 1.5 above).
"""
import argparse
import json
import math
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# the binary that renders and compares (`--bin`)
fresco = os.path.join(ROOT, "target", "release", "fresco")


def render(shot, frame, res, out, args):
    if os.path.exists(out):
        return
    cmd = [fresco, "render", os.path.join(ROOT, "fixtures", "shots", shot + ".usda"),
           "--frames", str(frame), "--res", res, "-o", out, "--quiet", "--no-preview"] + args
    subprocess.run(cmd, check=True)


def compare(test, ref):
    out = subprocess.run([fresco, "compare", "--json", test, ref],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def cpu_seconds(exr):
    with open(exr[:-len(".exr")] + ".json") as f:
        return json.load(f)["seconds"]["cpu"]


def loglog(points, x):
    """y at x on the log-log polyline through `points` (None outside it)."""
    points = sorted(points)
    for (x0, y0), (x1, y1) in zip(points, points[1:]):
        if x0 <= x <= x1:
            t = (math.log(x) - math.log(x0)) / (math.log(x1) - math.log(x0))
            return math.exp(math.log(y0) + t * (math.log(y1) - math.log(y0)))
    return None


METRICS = ("rmse", "display_rmse", "rel_mse")


def main():
    global fresco
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--res", nargs="+", default=["256x144", "640x360"])
    p.add_argument("--shots", nargs="+", default=["helico", "car", "killeroo", "glossy"])
    p.add_argument("--frame", nargs="*", default=["glossy=4"],
                   help="SHOT=FRAME for shots not compared at frame 1")
    p.add_argument("--quality", nargs="+", default=["0.5", "1", "2", "4", "8"])
    p.add_argument("--spp", nargs="+", default=["4", "16", "64", "256"])
    p.add_argument("--ref-spp", default="1024")
    p.add_argument("--bin", default=fresco)
    p.add_argument("--tolerance-exponent", type=float)
    a = p.parse_args()
    fresco = os.path.abspath(a.bin)
    frames = dict(f.split("=") for f in a.frame)
    os.makedirs(a.out, exist_ok=True)

    print("| shot | res | run | CPU s | linear RMSE | display RMSE | rel MSE "
          "| `mis` at equal CPU s: RMSE / display / rel MSE | ratios |")
    print("|---|---|---|---:|---:|---:|---:|---|---|")
    falls = []
    q = [float(x) for x in a.quality]
    steps = [(lo, hi) for lo in q for hi in q if abs(hi / lo - 4.0) < 1e-9]
    for res in a.res:
        for shot in a.shots:
            frame = frames.get(shot, "1")
            at = lambda tag: os.path.join(a.out, f"{shot}_{res}_{tag}.exr")
            ref = os.path.join(a.out, f"ref_{shot}_{res}.exr")
            render(shot, frame, res, ref, ["--mode", "mis", "--spp", a.ref_spp, "--seed", "11"])
            runs = {}
            e = a.tolerance_exponent
            for q in a.quality:
                args = ["--mode", "adaptive", "--quality", q]
                tag = "a" + q
                if e is not None:
                    args += ["--refine-tolerance", f"{0.02 / float(q) ** e:.6g}"]
                    tag += f"_t{e:g}"
                render(shot, frame, res, at(tag), args)
                runs["a" + q] = at(tag)
            for spp in a.spp:
                render(shot, frame, res, at("m" + spp), ["--mode", "mis", "--spp", spp])
                runs["m" + spp] = at("m" + spp)
            rows = {}
            for tag, exr in runs.items():
                e = compare(exr, ref)
                rows[tag] = (cpu_seconds(exr),) + tuple(e[m] for m in METRICS)
            mis = [v for k, v in rows.items() if k.startswith("m")]
            for tag, v in sorted(rows.items(), key=lambda kv: kv[1][0]):
                name = f"`mis` {tag[1:]} spp" if tag.startswith("m") else f"`adaptive` q {tag[1:]}"
                tail = "| |"
                if tag.startswith("a"):
                    at_mis = [loglog([(m[0], m[i]) for m in mis], v[0]) for i in (1, 2, 3)]
                    if None in at_mis:
                        tail = "| outside the `mis` ladder | |"
                    else:
                        tail = ("| " + " / ".join(f"{x:.4f}" if i < 2 else f"{x:.5f}"
                                                   for i, x in enumerate(at_mis))
                                + " | " + " / ".join(f"{v[i + 1] / x:.2f}"
                                                     for i, x in enumerate(at_mis)) + " |")
                print(f"| {shot} | {res} | {name} | {v[0]:.2f} | {v[1]:.4f} | {v[2]:.4f} "
                      f"| {v[3]:.5f} {tail}")
            fall = " / ".join(
                f"{rows['a' + fmt(lo)][1] / rows['a' + fmt(hi)][1]:.2f}" for lo, hi in steps)
            dearest = rows["m" + max(a.spp, key=int)][1]
            falls.append(f"| {shot} | {res} | {fall} | {dearest:.4f} |")
    print()
    labels = " / ".join(f"{fmt(lo)}->{fmt(hi)}" for lo, hi in steps)
    print(f"| shot | res | linear RMSE fall per 4x budget: q {labels} "
          f"| `mis` {max(a.spp, key=int)} spp RMSE (about twice the reference's own noise) |")
    print("|---|---|---|---:|")
    print("\n".join(falls))


def fmt(x):
    return f"{x:g}"


if __name__ == "__main__":
    sys.exit(main())
