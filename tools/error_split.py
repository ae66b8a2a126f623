#!/usr/bin/env python3
"""Where a sparse frame's display error is, and how much of it is noise:
two renders of the same frame with different seeds against a reference.
The display MSE (both images clipped to [0, 1]) of each render, split into
the variance between the seeds (half their mean squared difference) and
the rest (bias squared plus the reference's own noise), over all pixels,
per object (`objectId` AOV) and per pixel kind (`shaded` AOV: 1 where a
point of the pixel's own was shown).

    .venv/bin/python tools/error_split.py SEED_A.exr SEED_B.exr REFERENCE.exr

e.g. after `fresco render fixtures/shots/helico.usda --mode adaptive
--frames 8 --res 256x144 --seed 1 -o A.exr` (and `--seed 2 -o B.exr`)
against a 1024-spp `mis` render of frame 8.
"""

import sys

import numpy as np
import OpenEXR


def main():
    a, b, ref = (OpenEXR.File(p).channels() for p in sys.argv[1:4])
    rgb = lambda c: np.clip(c["RGB"].pixels.astype(np.float64), 0.0, 1.0)
    xa, xb, y = rgb(a), rgb(b), rgb(ref)
    mse_a = ((xa - y) ** 2).mean(axis=2)
    mse_b = ((xb - y) ** 2).mean(axis=2)
    variance = ((xa - xb) ** 2).mean(axis=2) / 2
    total = (mse_a + mse_b).sum() / 2
    objects, shaded = a["objectId"].pixels, a["shaded"].pixels
    regions = [("all pixels", np.ones(objects.shape, bool))]
    regions += [(f"object {int(o)}", objects == o) for o in np.unique(objects)]
    regions += [("own point shown", shaded == 1), ("reconstructed", shaded == 0)]
    print("region | pixels | share of display MSE | variance share of its MSE")
    for name, m in regions:
        mse = (mse_a[m].sum() + mse_b[m].sum()) / 2
        share_var = variance[m].sum() / mse if mse > 0 else 0.0
        print(f"{name} | {m.sum()} | {mse / total:.3f} | {share_var:.3f}")


if __name__ == "__main__":
    main()
