#!/usr/bin/env python3
"""Cross-check fresco's converged `mis` image against Mitsuba 3 on one frame.

    tools/mitsuba_check.sh SHOT.usda [--frame 1] [--res 320x180] [--spp 1024]
                           [--variants scalar_rgb,llvm_ad_rgb] [-o out/xcheck/NAME]

Steps: a white-metal override of the shot (tools/white_metals.py, see there
why); fresco renders it twice (seeds 1 and 2); `fresco mitsuba` writes the
same frame as a Mitsuba scene, which Mitsuba's `direct` integrator renders
twice per variant; pixels whose camera ray hits a mirror (which `direct`
does not follow) are masked out, with a one-pixel border; `fresco compare`
measures every pair. Agreement means: mean relative difference <= 1% and
RMSE(fresco, Mitsuba) (pooled over both seed pairs) no larger than the RMSE
between two seeds of either renderer (the difference between renderers is
within their noise). Two unbiased renderers are expected to differ by the RMS
of their two seed-pair RMSEs, printed beside it.
Writes results.json in the output folder and prints a table.
"""
import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np
import OpenEXR

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FRESCO = os.path.join(ROOT, "target", "release", "fresco")


def run(cmd, **kw):
    print("+", " ".join(cmd), file=sys.stderr)
    return subprocess.run(cmd, check=True, **kw)


def read_channel(path, name):
    with OpenEXR.File(path) as f:
        return np.array(f.channels()[name].pixels)


def write_mask(path, mask):
    rgb = np.repeat(mask.astype(np.float32)[:, :, None], 3, axis=2)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGB": rgb}) as f:
        f.write(path)


def resample_for_mitsuba(src, dst):
    """Mitsuba's envmap puts texel column i at u = (i+0.5)/W like fresco (USD)
    but row j at v = j/(H-1) where fresco has (j+0.5)/H. Resample the rows
    onto Mitsuba's grid with fresco's own bilinear lookup, so that both render
    the same radiance in every direction (a fraction-of-a-texel shift of the
    tiny lamps otherwise shows in every glossy highlight and penumbra)."""
    with OpenEXR.File(src) as f:
        ch = f.channels()
        img = np.array(ch["RGB"].pixels) if "RGB" in ch else np.stack([np.array(ch[c].pixels) for c in "RGB"], -1)
    img = img.astype(np.float64)
    h, w = img.shape[:2]
    x = np.arange(w).astype(np.float64)
    y = np.arange(h) / (h - 1) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[None, :, None], (y - y0)[:, None, None]
    t = lambda xx, yy: img[np.clip(yy, 0, h - 1)[:, None], np.mod(xx, w)[None, :]]
    out = (t(x0, y0) * (1 - fx) + t(x0 + 1, y0) * fx) * (1 - fy) + (t(x0, y0 + 1) * (1 - fx) + t(x0 + 1, y0 + 1) * fx) * fy
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGB": out.astype(np.float32)}) as f:
        f.write(dst)


def envmap_for_mitsuba(src, dst):
    """The environment on Mitsuba's texel grid. A fixture map is regenerated
    from its analytic definition (tools/make_envmaps.py) on that grid, so both
    renderers interpolate the same function sampled on their own grids;
    resampling the texels instead would blur the 2.5-texel lamps twice (our
    bilinear resample, then Mitsuba's bilinear lookup) and widen every
    penumbra. Any other map is resampled."""
    sys.path.insert(0, os.path.join(ROOT, "tools"))
    import make_envmaps

    fixture = os.path.join(make_envmaps.ENV_DIR, os.path.basename(src))
    analytic = make_envmaps.ANALYTIC.get(os.path.basename(src))
    if analytic is not None and os.path.isfile(fixture) and open(fixture, "rb").read() == open(src, "rb").read():
        make_envmaps.write_exr(dst, analytic("mitsuba"))
        return "analytic"
    resample_for_mitsuba(src, dst)
    return "resampled"


def compare(a, b, mask):
    out = run([FRESCO, "compare", a, b, "--mask", mask, "--json"], capture_output=True, text=True)
    return json.loads(out.stdout)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("shot")
    ap.add_argument("--frame", type=int, default=1)
    ap.add_argument("--res", default="320x180")
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--variants", default="scalar_rgb,llvm_ad_rgb")
    ap.add_argument("--sampler", default="multijitter")
    ap.add_argument("-o", "--output", default=None)
    ap.add_argument("--no-resample-envmap", dest="resample_envmap", action="store_false",
                    help="give Mitsuba the EXR as is (its texel grid is half a texel off ours)")
    args = ap.parse_args()
    name = os.path.splitext(os.path.basename(args.shot))[0]
    out = os.path.abspath(args.output or os.path.join(ROOT, "out", "xcheck", name))
    os.makedirs(out, exist_ok=True)
    shot = os.path.join(out, f"{name}_white_metals.usda")
    run([os.path.join(ROOT, ".venv", "bin", "python"), os.path.join(ROOT, "tools", "white_metals.py"), args.shot, shot])

    results = {"shot": os.path.abspath(args.shot), "frame": args.frame, "res": args.res, "spp": args.spp, "runs": {}}
    ours = {}
    for seed in (1, 2):
        path = os.path.join(out, f"fresco_seed{seed}.exr")
        t = time.time()
        run([FRESCO, "render", shot, "--mode", "mis", "--frames", str(args.frame), "--res", args.res,
             "--spp", str(args.spp), "--seed", str(seed), "-o", path, "--quiet"])
        results["runs"][f"fresco_seed{seed}"] = {"seconds": time.time() - t}
        ours[seed] = path

    mts_dir = os.path.join(out, "mitsuba_scene")
    run([FRESCO, "mitsuba", shot, "--frame", str(args.frame), "--res", args.res, "--spp", str(args.spp),
         "--sampler", args.sampler, "-o", mts_dir], capture_output=True)
    export = json.load(open(os.path.join(mts_dir, "export.json")))
    xml = open(export["xml"]).read()
    marker = 'name="filename" value="'
    if args.resample_envmap and marker + "/" in xml and ".exr" in xml:
        start = xml.index(marker) + len(marker)
        env = xml[start:xml.index('"', start)]
        if env.endswith(".exr"):
            local = os.path.join(mts_dir, "envmap_mitsuba_grid.exr")
            results["envmap_mitsuba_grid"] = {"file": local, "how": envmap_for_mitsuba(env, local)}
            xml = xml.replace(marker + env, marker + local)
            open(export["xml"], "w").write(xml)

    # mask: pixels whose first camera hit is a mirror, dilated by one pixel
    ids = read_channel(ours[1], "objectId")
    mirror = np.isin(ids, export["mirror_prims"])
    grown = mirror.copy()
    grown[1:, :] |= mirror[:-1, :]
    grown[:-1, :] |= mirror[1:, :]
    grown[:, 1:] |= mirror[:, :-1]
    grown[:, :-1] |= mirror[:, 1:]
    mask_path = os.path.join(out, "mask.exr")
    write_mask(mask_path, ~grown)

    import mitsuba as mi
    theirs = {}
    for variant in [v for v in args.variants.split(",") if v]:
        try:
            mi.set_variant(variant)
            scene = mi.load_file(export["xml"])
        except Exception as e:  # e.g. llvm_ad_rgb without libLLVM
            results["runs"][f"mitsuba_{variant}"] = {"error": str(e).splitlines()[0]}
            print(f"mitsuba {variant}: not available: {e}", file=sys.stderr)
            continue
        for seed in (1, 2):
            t = time.time()
            img = mi.render(scene, seed=seed)
            if variant.startswith("llvm"):
                import drjit as dr
                dr.eval(img)
                dr.sync_thread()
            seconds = time.time() - t
            path = os.path.join(out, f"mitsuba_{variant}_seed{seed}.exr")
            mi.Bitmap(img).write(path)
            results["runs"][f"mitsuba_{variant}_seed{seed}"] = {"seconds": seconds}
            theirs[(variant, seed)] = path

    rows = []
    noise_ours = compare(ours[1], ours[2], mask_path)
    rows.append(("fresco seed1 vs seed2", noise_ours))
    verdicts = {}
    for variant in sorted({v for v, _ in theirs}):
        noise_theirs = compare(theirs[(variant, 1)], theirs[(variant, 2)], mask_path)
        cross = compare(ours[1], theirs[(variant, 1)], mask_path)
        cross2 = compare(ours[2], theirs[(variant, 2)], mask_path)
        rows += [(f"mitsuba {variant} seed1 vs seed2", noise_theirs), (f"fresco vs mitsuba {variant} (seed1)", cross),
                 (f"fresco vs mitsuba {variant} (seed2)", cross2)]
        noise = min(noise_ours["rmse"], noise_theirs["rmse"])
        # both seed pairs pooled: one pair's RMSE is dominated by a handful of
        # lamp-lit pixels and swings by 20% from seed to seed
        pooled = ((cross["rmse"] ** 2 + cross2["rmse"] ** 2) / 2) ** 0.5
        mean_rel = (cross["mean_relative_difference"] + cross2["mean_relative_difference"]) / 2
        verdicts[variant] = {
            "mean_relative_difference": mean_rel,
            "rmse_cross": pooled,
            "rmse_noise_fresco": noise_ours["rmse"],
            "rmse_noise_mitsuba": noise_theirs["rmse"],
            # two unbiased renderers differ by the RMS of their seed-pair noises
            "rmse_cross_if_unbiased": ((noise_ours["rmse"] ** 2 + noise_theirs["rmse"] ** 2) / 2) ** 0.5,
            "agree": abs(mean_rel) <= 0.01 and pooled <= max(noise_ours["rmse"], noise_theirs["rmse"]),
            "within_smaller_noise": pooled <= noise,
        }
    results["comparisons"] = {name: r for name, r in rows}
    results["verdicts"] = verdicts
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump(results, f, indent=1)
    print(f"{'pair':44} {'rmse':>10} {'disp_rmse':>10} {'rel_mse':>10} {'mean rel diff':>14}")
    for name, r in rows:
        print(f"{name:44} {r['rmse']:10.5f} {r['display_rmse']:10.5f} {r['rel_mse']:10.6f} {100 * r['mean_relative_difference']:+13.3f}%")
    for k, v in results["runs"].items():
        print(f"{k:44} {v.get('seconds', float('nan')):8.2f} s {v.get('error', '')}")
    for variant, v in verdicts.items():
        print(f"verdict {variant}: {'AGREE' if v['agree'] else 'DISAGREE'} {v}")
    return 0 if verdicts and all(v["agree"] for v in verdicts.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
