#!/usr/bin/env bash
# The Python package, called by scripts/setup.sh once MuJoCo's library is in .mujoco/lib:
# a virtual environment in .venv (nothing touches the system Python) with maturin, pytest and
# Gymnasium's MuJoCo envs (the benchmark compares with HalfCheetah-v5),
# and the coadapt package built from crates/py + python/ (release, abi3) and installed into
# it with its dependencies (numpy, gymnasium, pandas, and the mujoco wheel whose libmujoco
# the extension loads). Re-running rebuilds only what changed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"

# Debian's python3 has no venv module until python3-venv is installed.
make_venv() {
  local python
  python="$(command -v python3 || command -v python || true)"
  [[ -n "$python" ]] || { echo "setup-python.sh: python3 (>= 3.9) is needed for the Python package" >&2; exit 1; }
  if "$python" -m venv "$venv" 2>/dev/null; then return 0; fi
  if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null; then
    echo "Installing Debian's python3-venv..."
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null
    rm -rf "$venv"
    "$python" -m venv "$venv" && return 0
  fi
  echo "setup-python.sh: cannot create $venv: install python3-venv (Debian/Ubuntu)" >&2
  exit 1
}

[[ -x "$venv/bin/python" ]] || { echo "Creating $venv..."; make_venv; }
pip=("$venv/bin/python" -m pip --quiet --disable-pip-version-check)
"${pip[@]}" install "maturin>=1.9,<2" "pytest>=7" "gymnasium[mujoco]>=1.0" "mujoco==3.17.0"

echo "Building the coadapt Python package (release)..."
wheels="${CARGO_TARGET_DIR:-$root/target}/wheels"
rm -f "$wheels"/coadapt-*.whl
# No auditwheel repair: the extension loads libmujoco from the mujoco wheel, not a copy.
(cd "$root/python" && "$venv/bin/maturin" build --release --quiet --auditwheel skip --out "$wheels")
wheel="$(ls "$wheels"/coadapt-*.whl)"
# The version stays 0.1.0 between builds: reinstall the package itself, then its dependencies.
"${pip[@]}" install --force-reinstall --no-deps "$wheel"
"${pip[@]}" install "$wheel"
echo "coadapt installed in $venv ($("$venv/bin/python" -c 'import coadapt, gymnasium; print("gymnasium", gymnasium.__version__)'))"
