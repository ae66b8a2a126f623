#!/usr/bin/env bash
# The time-error tables of docs/method.md ("A posteriori refinement and
# --quality"): frame 1 of each shot at 256x144 against a 1024-spp `mis`
# reference (seed 11), every run the mean of seeds 0-2 (errors from
# `fresco compare`, seconds from the stats' seconds.total).
#   tools/quality_sweep.sh [OUT] [SHOT ...]     (default: out/quality, helico glossy)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
fresco="$root/target/release/fresco"
out="${1:-$root/out/quality}"
shift || true
if [ $# -eq 0 ]; then shots=(helico glossy); else shots=("$@"); fi
mkdir -p "$out"
common=(--frames 1 --res 256x144 --quiet --no-preview)

run() { # SHOT TAG ARGS...: prints the mean over seeds 0-2
  local shot=$1 tag=$2; shift 2
  for seed in 0 1 2; do
    "$fresco" render "$root/fixtures/shots/$shot.usda" "${common[@]}" --seed "$seed" \
      -o "$out/$shot.$tag.s$seed.exr" "$@" >/dev/null
    "$fresco" compare --json "$out/$shot.$tag.s$seed.exr" "$out/$shot.ref.exr" \
      >"$out/$shot.$tag.s$seed.cmp.json"
  done
  python3 - "$out/$shot.$tag" "$shot" "$tag" <<'PY'
import json, sys
base, shot, tag = sys.argv[1:]
cmp = [json.load(open(f"{base}.s{s}.cmp.json")) for s in range(3)]
sec = [json.load(open(f"{base}.s{s}.json"))["seconds"]["total"] for s in range(3)]
mean = lambda k: sum(c[k] for c in cmp) / 3
print(f"| {shot} | {tag} | {sum(sec) / 3:.2f} | {mean('rmse'):.4f} | "
      f"{mean('display_rmse'):.4f} | {mean('rel_mse'):.5f} |")
PY
}

echo "| shot | run | s | linear RMSE | display RMSE | rel. MSE |"
echo "|---|---|---|---|---|---|"
for shot in "${shots[@]}"; do
  [ -f "$out/$shot.ref.exr" ] || "$fresco" render "$root/fixtures/shots/$shot.usda" \
    "${common[@]}" --mode mis --spp 1024 --seed 11 -o "$out/$shot.ref.exr" >/dev/null
  for spp in 16 32 64 128; do run "$shot" "mis-$spp" --mode mis --spp "$spp"; done
  for q in 0.25 0.5 1 2 4; do run "$shot" "q-$q" --mode adaptive --quality "$q"; done
  for n in 16 64 256; do
    run "$shot" "no-refine-nmax-$n" --mode adaptive --nmax "$n" --refine-tolerance 0
  done
done
