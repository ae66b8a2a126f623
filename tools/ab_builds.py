#!/usr/bin/env python3
"""Two builds of `fresco` on the same frames, alternated run by run (the
order flipped every run, since this machine's speed drifts by tens of per
cent within minutes): the median of each build's summed `seconds.render`
and `seconds.cpu` over the frames, its rays, and with --errors the linear
RMSE / display RMSE / relative MSE over frames 4, 8 and 12 against 1024-spp
`mis` references (rendered the first time into OUT_DIR/ref, as
tools/sequence_check.py does).

    python3 tools/ab_builds.py OUT_DIR BIN_A BIN_B --shot helico --mode mis
        [--frames 1-3] [--runs 5] [--res 256x144] [--errors]
        [fresco render flags, e.g. --spp 64]

Prints one line per build: `NAME render S (min S max S) cpu S rays R [lin /
disp / rel]`.
"""

import argparse
import json
import statistics
from pathlib import Path

from sequence_check import errors, references, render


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--shot", default="helico")
    ap.add_argument("--mode", default="mis")
    ap.add_argument("--frames", default="1-3")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--res", default="256x144")
    ap.add_argument("--errors", action="store_true")
    a, extra = ap.parse_known_args()
    first, _, last = a.frames.partition("-")
    frames = range(int(first), int(last or first) + 1)
    checked = [f for f in (4, 8, 12) if f in frames]
    builds = {"A": a.a, "B": a.b}
    seconds = {k: [] for k in builds}
    cpu = {k: [] for k in builds}
    rays, errs = {}, {}
    for run in range(a.runs):
        order = "AB" if run % 2 == 0 else "BA"
        for k in order:
            out = a.out / f"{a.shot}-{a.mode}-{k}-{run}"
            render(builds[k], a.shot, a.mode, a.frames, a.res, out, extra)
            stats = [json.loads((out / f"f.{f:04d}.json").read_text()) for f in frames]
            seconds[k].append(sum(s["seconds"]["render"] for s in stats))
            cpu[k].append(sum(s["seconds"]["cpu"] for s in stats))
            rays[k] = sum(s["rays_total"] for s in stats)
            if a.errors and checked and k not in errs:
                ref = references(builds["A"], a.out, a.shot, a.res, checked)
                errs[k] = errors(builds[k], out, ref, checked)
    for k, binary in builds.items():
        line = (f"{binary.name} render {statistics.median(seconds[k]):.3f} "
                f"(min {min(seconds[k]):.3f} max {max(seconds[k]):.3f}) "
                f"cpu {statistics.median(cpu[k]):.3f} rays {rays[k]}")
        if k in errs:
            line += " lin / disp / rel {:.5f} / {:.5f} / {:.6f}".format(*errs[k])
        print(line)


if __name__ == "__main__":
    main()
