#!/usr/bin/env bash
# The long-shot benchmark of the README ("Long shots"): helico_long (the
# rotor spins for 240 frames under a still camera) rendered `cached` and
# `adaptive` in one run, per-frame seconds (the stats' seconds.total) over
# frames 2-25 and the last 24, cache entries against the frame's target
# points, peak memory, and the error of both modes against 1024-spp `mis`
# references (seed 11) at a few frames.
#   tools/long_shot.sh [OUT] [RES] [LAST]    (default: out/long 640x360 240)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
fresco="$root/target/release/fresco"
out="${1:-$root/out/long}"
res="${2:-640x360}"
last="${3:-240}"
shot="$root/fixtures/shots/helico_long.usda"
checks="$((last / 4)),$((last / 2)),$last"
mkdir -p "$out"
common=(--res "$res" --quiet --no-preview)

for mode in cached adaptive; do
  "$fresco" render "$shot" "${common[@]}" --mode "$mode" --frames "1-$last" \
    -o "$out/$mode/f.####.exr" >/dev/null
done
[ -f "$out/ref/f.$(printf %04d "$last").exr" ] || "$fresco" render "$shot" "${common[@]}" \
  --mode mis --spp 1024 --seed 11 --frames "$checks" -o "$out/ref/f.####.exr" >/dev/null
for mode in cached adaptive; do
  for f in ${checks//,/ }; do
    F=$(printf %04d "$f")
    "$fresco" compare --json "$out/$mode/f.$F.exr" "$out/ref/f.$F.exr" >"$out/$mode/f.$F.cmp.json"
  done
done

python3 - "$out" "$last" "$checks" <<'PY'
import json, sys
out, last, checks = sys.argv[1], int(sys.argv[2]), [int(c) for c in sys.argv[3].split(",")]
stats = {m: [json.load(open(f"{out}/{m}/f.{f:04d}.json")) for f in range(1, last + 1)]
         for m in ("cached", "adaptive")}
mean = lambda xs: sum(xs) / len(xs)
sec = lambda m, a, b: mean([s["seconds"]["total"] for s in stats[m][a:b]])
print("| mode | s/frame, frames 2-25 | s/frame, last 24 | rays/frame, last 24 | "
      "linear RMSE | display RMSE | rel. MSE | peak memory |")
print("|---|---|---|---|---|---|---|---|")
for m in ("cached", "adaptive"):
    cmp = [json.load(open(f"{out}/{m}/f.{f:04d}.cmp.json")) for f in checks]
    err = lambda k: mean([c[k] for c in cmp])
    rays = mean([s["rays_total"] for s in stats[m][-24:]])
    peak = max(s.get("peak_rss_bytes", 0) for s in stats[m]) / 2**20
    print(f"| {m} | {sec(m, 1, 25):.3f} | {sec(m, last - 24, last):.3f} | {rays / 1e6:.2f} M | "
          f"{err('rmse'):.4f} | {err('display_rmse'):.4f} | {err('rel_mse'):.5f} | {peak:.0f} MiB |")
ratio = [sec("cached", a, b) / sec("adaptive", a, b) for a, b in ((1, 25), (last - 24, last))]
print(f"\ncached / adaptive per frame: {ratio[0]:.2f} (frames 2-25), {ratio[1]:.2f} (last 24)")
print("\n| frame | cache entries | target points | entries / target | thinned | bytes |")
print("|---|---|---|---|---|---|")
for f in sorted({2, 10, 25, last // 2, last}):
    c = stats["cached"][f - 1]["sparse"]["cache"]
    print(f"| {f} | {c['entries']} | {c['target_points']} | "
          f"{c['entries'] / max(c['target_points'], 1):.2f} | {c['thinned']} | {c['bytes']} |")
stage_names = [s["name"] for s in stats["cached"][-1]["sparse"]["stages"]]
print("\n| stage (mean of the last 24 frames) | cached s | adaptive s |")
print("|---|---|---|")
for name in stage_names:
    row = []
    for m in ("cached", "adaptive"):
        v = [st["seconds"] for s in stats[m][-24:] for st in s["sparse"]["stages"] if st["name"] == name]
        row.append(f"{mean(v):.3f}" if v else "-")
    print(f"| {name} | {row[0]} | {row[1]} |")
PY
