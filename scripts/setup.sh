#!/usr/bin/env bash
# Idempotent setup of everything the build, the runs and the tests need on a fresh machine:
# - MuJoCo's native library from the PyPI wheel into .mujoco/lib (cargo then finds it through
#   .cargo/config.toml: link dir + rpath; nothing to export);
# - headless Chromium (Debian's `chromium`), which the report's browser test renders with.
# - the Python package in .venv (scripts/setup-python.sh), which the Python tests import.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

# The report test opens index.html in headless Chromium. Installed with apt-get when missing;
# where that cannot work (no root, no apt), say so and how to get it, and go on: only that
# one test needs it.
install_chromium() {
  if command -v chromium >/dev/null || command -v chromium-browser >/dev/null; then return 0; fi
  if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null; then
    echo "Installing Debian's chromium (for the report's browser test)..."
    if apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; then
      return 0
    fi
  fi
  echo "setup.sh: WARNING: could not install chromium; the report's browser test will fail." >&2
  echo "          Install it yourself: sudo apt-get install -y chromium (Debian/Ubuntu)" >&2
}
install_chromium
# The one place the MuJoCo version is pinned; it must match mujoco-rs's "+mj-X.Y.Z" suffix.
MUJOCO_VERSION="3.17.0"
lib_dir="$root/.mujoco/lib"
so="$lib_dir/libmujoco.so.$MUJOCO_VERSION"

if [[ -f "$so" && -L "$lib_dir/libmujoco.so" ]]; then
  echo "MuJoCo $MUJOCO_VERSION already set up in $lib_dir"
  # The Python package (.venv): the last step, as at the end of this script.
  exec "$root/scripts/setup-python.sh"
fi

python="$(command -v python3 || command -v python || true)"
[[ -n "$python" ]] || { echo "setup.sh: python3 with pip is needed to fetch the mujoco wheel" >&2; exit 1; }

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
echo "Fetching the mujoco==$MUJOCO_VERSION wheel (native library only)..."
"$python" -m pip download --quiet --no-deps --only-binary=:all: \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
  --python-version 3.11 --implementation cp -d "$tmp" "mujoco==$MUJOCO_VERSION"
wheel="$(ls "$tmp"/mujoco-"$MUJOCO_VERSION"-*.whl | head -n1)"
mkdir -p "$lib_dir"
"$python" - "$wheel" "$MUJOCO_VERSION" "$lib_dir" <<'PY'
import sys, zipfile, os
wheel, version, out = sys.argv[1:]
name = f"mujoco/libmujoco.so.{version}"
with zipfile.ZipFile(wheel) as z:
    data = z.read(name)
tmp = os.path.join(out, f".libmujoco.so.{version}.tmp")
with open(tmp, "wb") as f:
    f.write(data)
os.replace(tmp, os.path.join(out, f"libmujoco.so.{version}"))
PY
ln -sfn "libmujoco.so.$MUJOCO_VERSION" "$lib_dir/libmujoco.so"
echo "MuJoCo $MUJOCO_VERSION installed in $lib_dir"

# ---- The Python package: a .venv with coadapt built and installed (needs MuJoCo's library
# above to link). Kept in its own script; see scripts/setup-python.sh.
"$root/scripts/setup-python.sh"
