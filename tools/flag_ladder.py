#!/usr/bin/env python3
"""One `fresco render` flag weighed at equal CPU time (docs/performance.md,
"twelfth pass"): each shot's frames 1-N rendered `cached` at several
qualities, with and without FLAG, alternated run by run on the same
machine; prints per shot and quality the rays and CPU seconds a frame
(means of frames 2-N, CPU the mean over the runs), the linear RMSE /
display RMSE / relative MSE over frames 4, 8, 12 against 1024-spp `mis`,
and the errors without FLAG over the errors with it at equal CPU: the
error the run with FLAG reaches on its own quality curve at the CPU time
the run without it took (log-log interpolation, extrapolated along the
end segment outside the curve), and the same at equal rays (exact where
CPU time drifts with the machine by 10-20 % between identical runs).

    python3 tools/flag_ladder.py OUT_DIR --flag=--initial-everywhere
        [--shots helico glossy killeroo] [--quality 0.5 1 2] [--runs 2]
        [--frames 12] [--res 256x144] [--bin BIN] [--mode cached]

A default weighed against an older setting is `--without=FLAG` instead
(e.g. `--without=--probe-directions=4`): "with" is then the default
render and "without" the render with FLAG.

Renders references the first time, into OUT_DIR/ref, as
tools/sequence_check.py does.
"""

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

from sequence_check import REPO, errors, references, render


def at_equal_cost(curve, cpu, metric):
    """`curve`: (cost, errors) per quality, cheapest first; the error
    `metric` it reaches at cost `cpu`, log-log between its neighbouring
    points."""
    xs = [math.log(c) for c, _ in curve]
    ys = [math.log(e[metric]) for _, e in curve]
    x = math.log(cpu)
    i = 0
    while i < len(xs) - 2 and x > xs[i + 1]:
        i += 1
    t = (x - xs[i]) / (xs[i + 1] - xs[i])
    return math.exp(ys[i] + t * (ys[i + 1] - ys[i]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--flag", help="the flag weighed, e.g. --flag=--initial-everywhere")
    ap.add_argument("--without", help="the flag of the \"without\" renders instead")
    ap.add_argument("--shots", nargs="+", default=["helico", "glossy", "killeroo"])
    ap.add_argument("--quality", nargs="+", type=float, default=[0.5, 1.0, 2.0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--res", default="256x144")
    ap.add_argument("--mode", default="cached")
    ap.add_argument("--bin", type=Path, default=REPO / "target" / "release" / "fresco")
    a = ap.parse_args()
    if (a.flag is None) == (a.without is None):
        ap.error("give --flag or --without")
    if len(a.quality) < 2:
        ap.error("--quality needs two values or more (the curve to interpolate)")
    checked = [f for f in (4, 8, 12) if f <= a.frames]
    ways = {"with": [a.flag] if a.flag else [], "without": [a.without] if a.without else []}
    named = f"`{a.flag}` is \"with\"" if a.flag else f"`{a.without}` is \"without\""
    print(f"`{a.mode}` frames 2-{a.frames} at {a.res}, {a.runs} alternated runs; "
          f"errors over frames {checked} against 1024-spp `mis`; {named}.\n")
    print("| shot, q | rays a frame, with -> without | CPU s, with -> without "
          "| with: linear / display RMSE / rel. MSE | without | without / with at equal CPU "
          "| at equal rays |")
    print("|---|---|---|---|---|---|---|")
    for shot in a.shots:
        ref = references(a.bin, a.out, shot, a.res, checked)
        rows = {}
        for q in sorted(a.quality):
            cpu = {w: [] for w in ways}
            rays, errs = {}, {}
            for k in range(a.runs):
                for way, extra in ways.items():
                    run = a.out / f"{shot}-q{q:g}-{way}-{a.res}-{k}"
                    render(a.bin, shot, a.mode, f"1-{a.frames}", a.res, run,
                           ["--quality", f"{q:g}", *extra])
                    stats = [json.loads((run / f"f.{f:04d}.json").read_text())
                             for f in range(2, a.frames + 1)]
                    cpu[way].append(statistics.mean(s["seconds"]["cpu"] for s in stats))
                    rays[way] = statistics.mean(s["rays_total"] for s in stats)
                    errs[way] = errors(a.bin, run, ref, checked)
            rows[q] = ({w: statistics.mean(c) for w, c in cpu.items()}, rays, errs)
        curves = [[(rows[q][c]["with"], rows[q][2]["with"]) for q in sorted(rows)]
                  for c in (0, 1)]
        err = lambda e: f"{e[0]:.5f} / {e[1]:.5f} / {e[2]:.5f}"
        for q, (cpu, rays, errs) in sorted(rows.items()):
            equal = " | ".join(" / ".join(
                f"{errs['without'][m] / at_equal_cost(curve, cost['without'], m):.2f}"
                for m in range(3)) for curve, cost in zip(curves, (cpu, rays)))
            print(f"| {shot}, {q:g} | {rays['with'] / 1e3:.0f} k -> {rays['without'] / 1e3:.0f} k "
                  f"| {cpu['with']:.3f} -> {cpu['without']:.3f} | {err(errs['with'])} "
                  f"| {err(errs['without'])} | {equal} |")


if __name__ == "__main__":
    sys.exit(main())
