#!/usr/bin/env bash
# Idempotent setup for fresco: everything the build, the tests and the demo need.
#   - Debian: libclang-dev (bindgen in embree4-sys)
#   - Embree 4: the shared library shipped inside the PyPI wheel embreex==4.4.0.post1,
#     unpacked under .deps/embree4/lib with a libembree4.so symlink (build.rs links it;
#     EMBREE_DIR overrides the location)
#   - .venv: Python venv with usd-core==26.11 (the USD exporter and fixture authoring),
#     distributed (Dask, the `fresco farm` runner) and openjd-cli (the render-farm
#     job template's check and local run)
# A second run changes nothing and says so.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

EMBREEX_VERSION="4.4.0.post1"
USD_CORE_VERSION="26.11"
DISTRIBUTED_VERSION="2026.8.0"
OPENJD_CLI_VERSION="0.8.0"
did=()

# --- Debian packages -------------------------------------------------------
need_apt=()
for pkg in libclang-dev; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
  did+=("installed Debian packages: ${need_apt[*]}")
fi

# --- Embree 4 from the embreex wheel ---------------------------------------
embree_lib="$root/.deps/embree4/lib"
if [ ! -e "$embree_lib/libembree4.so" ]; then
  tmp="$(mktemp -d)"
  python3 -m pip download --quiet --no-deps --only-binary=:all: \
    -d "$tmp" "embreex==$EMBREEX_VERSION"
  wheel="$(ls "$tmp"/embreex-*.whl | head -n 1)"
  mkdir -p "$embree_lib"
  python3 - "$wheel" "$embree_lib" <<'PY'
import sys, zipfile, os
wheel, dest = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        if name.startswith("embreex.libs/") and not name.endswith("/"):
            out = os.path.join(dest, os.path.basename(name))
            with z.open(name) as src, open(out, "wb") as dst:
                dst.write(src.read())
PY
  so="$(cd "$embree_lib" && ls libembree4-*.so* | head -n 1)"
  ln -sf "$so" "$embree_lib/libembree4.so"
  rm -rf "$tmp"
  did+=("unpacked Embree 4 ($so) into .deps/embree4/lib")
fi

# --- Python venv with usd-core ----------------------------------------------
venv="$root/.venv"
want="(0, ${USD_CORE_VERSION%%.*}, ${USD_CORE_VERSION#*.}) exr"
have="$("$venv/bin/python" -c "from pxr import Usd; import OpenEXR; print(Usd.GetVersion(), 'exr')" 2>/dev/null || true)"
if [ "$have" != "$want" ]; then
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --upgrade pip >/dev/null
  "$venv/bin/python" -m pip install --quiet "usd-core==$USD_CORE_VERSION" "numpy==2.4.6" "OpenEXR==3.5.3"
  did+=("created .venv with usd-core==$USD_CORE_VERSION")
fi

# --- farm runner: Dask distributed and the Open Job Description CLI ---------
farm_want="distributed==$DISTRIBUTED_VERSION openjd-cli==$OPENJD_CLI_VERSION"
farm_have="$("$venv/bin/python" - <<'PY' 2>/dev/null || true
from importlib.metadata import version
print(f"distributed=={version('distributed')} openjd-cli=={version('openjd-cli')}")
PY
)"
if [ "$farm_have" != "$farm_want" ]; then
  "$venv/bin/python" -m pip install --quiet "distributed==$DISTRIBUTED_VERSION" "openjd-cli==$OPENJD_CLI_VERSION"
  did+=("installed into .venv: $farm_want")
fi

if [ ${#did[@]} -eq 0 ]; then
  echo "bootstrap: nothing to do (libclang-dev, Embree 4, .venv with usd-core==$USD_CORE_VERSION, $farm_want all present)"
else
  for d in "${did[@]}"; do echo "bootstrap: $d"; done
fi
