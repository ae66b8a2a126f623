#!/usr/bin/env python3
"""Per-frame cost of `cached` against `adaptive` (issue 11's table): each
shot's frames 1-N rendered in both modes, alternated run by run on the same
machine, and a markdown table of the render seconds a frame (mean of frames
2-N, one column entry per run), their ratio (`cached` over `adaptive`, sums
over the runs), rays a frame, and the linear RMSE / display RMSE / relative
MSE over frames 4, 8, 12 against 1024-spp `mis` references (seed 11).

    python3 tools/cached_ratio.py OUT_DIR [--shots helico car killeroo glossy]
        [--runs 2] [--frames 12] [--res 256x144] [--bin BIN] [--tag NAME]
        [fresco render flags, e.g. --quality 4]

The machine's speed drifts between runs (by up to 30 % here); alternating the
modes within each run keeps the drift out of the ratio as far as it can.
Renders references the first time, into OUT_DIR/ref, as
tools/sequence_check.py does.
"""

import argparse
import json
import statistics
import sys
from pathlib import Path

from sequence_check import REPO, errors, references, render

MODES = ("adaptive", "cached")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--shots", nargs="+", default=["helico", "car", "killeroo", "glossy"])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--res", default="256x144")
    ap.add_argument("--bin", type=Path, default=REPO / "target" / "release" / "fresco")
    ap.add_argument("--tag", default="run", help="names this run's folders in OUT_DIR")
    a, extra = ap.parse_known_args()
    checked = [f for f in (4, 8, 12) if f <= a.frames]
    rows = []
    for shot in a.shots:
        ref = references(a.bin, a.out, shot, a.res, checked)
        seconds = {m: [] for m in MODES}
        rays, errs = {}, {}
        for k in range(a.runs):
            for mode in MODES:
                run = a.out / f"{a.tag}-{shot}-{mode}-{a.res}-{k}"
                render(a.bin, shot, mode, f"1-{a.frames}", a.res, run, extra)
                stats = [json.loads((run / f"f.{f:04d}.json").read_text())
                         for f in range(2, a.frames + 1)]
                seconds[mode].append(statistics.mean(s["seconds"]["render"] for s in stats))
                rays[mode] = statistics.mean(s["rays_total"] for s in stats)
                errs[mode] = errors(a.bin, run, ref, checked)
        ratio = sum(seconds["cached"]) / sum(seconds["adaptive"])
        rows.append((shot, seconds, ratio, rays, errs))
    flags = f", `{' '.join(extra)}`" if extra else ""
    print(f"Frames 2-{a.frames} at {a.res}{flags}, {a.runs} alternated runs; errors over "
          f"frames {checked} against 1024-spp `mis`.\n")
    print("| shot | `adaptive` s | `cached` s | ratio | `cached` rays | `adaptive` rays "
          "| `cached` linear / display RMSE / rel. MSE | `adaptive` |")
    print("|---|---:|---:|---:|---:|---:|---|---|")
    err = lambda e: f"{e[0]:.4f} / {e[1]:.4f} / {e[2]:.5f}"
    for shot, seconds, ratio, rays, errs in rows:
        print(f"| {shot} | {' / '.join(f'{s:.3f}' for s in seconds['adaptive'])} "
              f"| {' / '.join(f'{s:.3f}' for s in seconds['cached'])} | {ratio:.2f} "
              f"| {rays['cached'] / 1e3:.0f} k | {rays['adaptive'] / 1e3:.0f} k "
              f"| {err(errs['cached'])} | {err(errs['adaptive'])} |")


if __name__ == "__main__":
    sys.exit(main())
