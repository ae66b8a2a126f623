#!/usr/bin/env python3
"""Per-stage cost and error of a short sequence, for comparing two builds
or two modes on the same machine in the same run.

    python3 tools/sequence_check.py OUT_DIR SHOT MODE [--bin BIN] [--frames 12]
        [--res 256x144] [--tag NAME] [other fresco render flags]

Renders frames 1-N of fixtures/shots/SHOT.usda in MODE, prints the mean of
frames 2-N of the render time, CPU time, rays and every stage's seconds
(the stats' `sparse.stages`), and the mean linear RMSE, display RMSE and
relative MSE over frames 4, 8, 12 (those <= N) against 1024-spp `mis`
references (seed 11), which are rendered into OUT_DIR/ref the first time and
kept.
"""

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def render(binary, shot, mode, frames, res, out, extra):
    cmd = [str(binary), "render", str(REPO / "fixtures" / "shots" / f"{shot}.usda"),
           "--mode", mode, "--frames", frames, "--res", res,
           "-o", str(out / "f.####.exr"), "--quiet", "--no-preview", *extra]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def references(binary, out, shot, res, checked):
    """The folder of the 1024-spp `mis` references (seed 11) of frames
    `checked`, rendering the ones it does not hold yet."""
    ref = out / "ref" / f"{shot}-{res}"
    missing = [f for f in checked if not (ref / f"f.{f:04d}.exr").exists()]
    if missing:
        render(binary, shot, "mis", ",".join(map(str, missing)), res, ref,
               ["--spp", "1024", "--seed", "11"])
    return ref


def errors(binary, run, ref, checked):
    """Mean linear RMSE, display RMSE and relative MSE of frames `checked`
    of `run` against `ref` (`fresco compare`)."""
    out = []
    for f in checked:
        text = subprocess.run([str(binary), "compare", "--json", str(run / f"f.{f:04d}.exr"),
                               str(ref / f"f.{f:04d}.exr")],
                              check=True, capture_output=True, text=True).stdout
        out.append(json.loads(text))
    mean = statistics.mean
    return (mean(e["rmse"] for e in out), mean(e["display_rmse"] for e in out),
            mean(e["rel_mse"] for e in out))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("shot")
    ap.add_argument("mode")
    ap.add_argument("--bin", type=Path, default=REPO / "target" / "release" / "fresco")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--res", default="256x144")
    ap.add_argument("--tag", default="run")
    a, extra = ap.parse_known_args()
    checked = [f for f in (4, 8, 12) if f <= a.frames]
    ref = references(a.bin, a.out, a.shot, a.res, checked)
    run = a.out / f"{a.tag}-{a.shot}-{a.mode}-{a.res}"
    render(a.bin, a.shot, a.mode, f"1-{a.frames}", a.res, run, extra)
    stats = [json.loads((run / f"f.{f:04d}.json").read_text()) for f in range(2, a.frames + 1)]
    mean = statistics.mean
    print(f"{a.tag} {a.shot} {a.mode} {a.res}, frames 2-{a.frames}: "
          f"render {mean(s['seconds']['render'] for s in stats):.4f} s, "
          f"cpu {mean(s['seconds']['cpu'] for s in stats):.4f} s, "
          f"rays {mean(s['rays_total'] for s in stats) / 1e3:.0f} k")
    stages = {}
    for s in stats:
        for st in s.get("sparse", {}).get("stages", []):
            stages.setdefault(st["name"], []).append(st)
    for name, runs in stages.items():
        print(f"  {name:15s} {sum(r['seconds'] for r in runs) / len(stats):.4f} s"
              f"  {sum(r['rays'] for r in runs) / len(stats) / 1e3:7.0f} k rays"
              f"  count {sum(r['count'] for r in runs) / len(stats):8.0f}")
    if checked:
        linear, display, relative = errors(a.bin, run, ref, checked)
        print(f"  errors over frames {checked}: linear RMSE {linear:.5f}, "
              f"display RMSE {display:.5f}, relative MSE {relative:.5f}")

if __name__ == "__main__":
    sys.exit(main())
