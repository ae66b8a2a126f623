#!/usr/bin/env python3
"""One build's errors over several seeds: each shot's frames 1-12 rendered
once per seed, and the linear RMSE / display RMSE / relative MSE over
frames 4, 8 and 12 against 1024-spp `mis` references (seed 11, rendered the
first time into OUT_DIR/ref, as tools/sequence_check.py does), averaged
over the seeds, with each seed's relative MSE and the rays a frame.

    python3 tools/seed_sweep.py OUT_DIR [--bin BIN] [--shots helico car]
        [--mode adaptive] [--seeds 0,1,2] [--res 256x144]
        [fresco render flags, e.g. --quality 4]

Two builds are compared by running it once with each `--bin`.
"""

import argparse
import json
import shutil
import statistics
from pathlib import Path

from sequence_check import REPO, errors, references, render

CHECKED = [4, 8, 12]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--bin", type=Path, default=REPO / "target" / "release" / "fresco")
    ap.add_argument("--shots", nargs="+", default=["helico", "car", "killeroo", "glossy"])
    ap.add_argument("--mode", default="adaptive")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--res", default="256x144")
    a, extra = ap.parse_known_args()
    seeds = [int(s) for s in a.seeds.split(",")]
    for shot in a.shots:
        ref = references(a.bin, a.out, shot, a.res, CHECKED)
        runs = []
        for seed in seeds:
            run = a.out / f"sweep-{shot}-{a.mode}-{seed}"
            shutil.rmtree(run, ignore_errors=True)
            render(a.bin, shot, a.mode, "1-12", a.res, run, ["--seed", str(seed), *extra])
            rays = statistics.mean(json.loads((run / f"f.{f:04d}.json").read_text())["rays_total"]
                                   for f in range(1, 13))
            runs.append((errors(a.bin, run, ref, CHECKED), rays))
            shutil.rmtree(run)
        lin, disp, rel = (statistics.mean(e[k] for e, _ in runs) for k in range(3))
        rays = statistics.mean(r for _, r in runs)
        flags = f" {' '.join(extra)}" if extra else ""
        print(f"{shot} {a.mode}{flags}, seeds {a.seeds}: {lin:.5f} / {disp:.5f} / {rel:.6f}, "
              f"{rays / 1e3:.0f} k rays a frame; relative MSE by seed "
              f"{', '.join(f'{e[2]:.6f}' for e, _ in runs)}", flush=True)


if __name__ == "__main__":
    main()
