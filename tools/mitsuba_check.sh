#!/usr/bin/env bash
# Development cross-check against Mitsuba 3 (not a product dependency).
# Makes .venv-mitsuba (mitsuba==3.9.1) and Debian's libllvm19 (for the
# llvm_ad_rgb variant) on first use, builds fresco, then runs mitsuba_check.py.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
tools/bootstrap.sh >/dev/null
if ! .venv-mitsuba/bin/python -c "import mitsuba, OpenEXR" 2>/dev/null; then
  python3 -m venv .venv-mitsuba
  .venv-mitsuba/bin/pip install --quiet "mitsuba==3.9.1" "numpy==2.4.6" "OpenEXR==3.5.3"
fi
if ! dpkg -s libllvm19 >/dev/null 2>&1; then
  if [ "$(id -u)" -ne 0 ]; then SUDO=sudo; else SUDO=; fi
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq libllvm19 >/dev/null || echo "libllvm19 unavailable: llvm_ad_rgb will be skipped"
fi
llvm="$(ls /usr/lib/llvm-19/lib/libLLVM-19.so* /usr/lib/x86_64-linux-gnu/libLLVM-19.so* 2>/dev/null | head -n 1 || true)"
[ -n "$llvm" ] && export DRJIT_LIBLLVM_PATH="$llvm"
cargo build --release --quiet
exec .venv-mitsuba/bin/python tools/mitsuba_check.py "$@"
