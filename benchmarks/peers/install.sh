#!/usr/bin/env bash
# Set up the peer methods of the skeleton benchmark, each in its own virtual environment:
#
#   $ROOTSCOPE_PEERS/pc-skeletor/venv   pc-skeletor 1.0.0 (Laplacian-based contraction, LBC)
#   $ROOTSCOPE_PEERS/pytlidar/venv      PyTLidar (TreeQSM's Python port: cylinder models)
#
# ROOTSCOPE_PEERS defaults to ~/.cache/rootscope-peers. Idempotent: a venv whose peer
# already imports is left alone (FORCE=1 reinstalls). Needs root (or sudo) for apt.
#
#   bash benchmarks/peers/install.sh            # both
#   bash benchmarks/peers/install.sh pytlidar   # one
#
# Plain `pip install pc-skeletor` fails on Python 3.11 (mistree needs a Fortran build
# without build isolation, and pc-skeletor pins old versions), so it goes in steps:
# apt gfortran + libusb (open3d loads libusb), the runtime deps, mistree without
# build isolation against setuptools<65 (numpy.distutils), then pc-skeletor --no-deps.
set -euo pipefail

PEERS="${ROOTSCOPE_PEERS:-$HOME/.cache/rootscope-peers}"
PYTHON="${PYTHON:-python3}"
PYTLIDAR_VERSION="${PYTLIDAR_VERSION:-1.1.2}"  # the version the adapter was written against
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
FORCE="${FORCE:-0}"
WHICH=("$@")
[ ${#WHICH[@]} -eq 0 ] && WHICH=(pc-skeletor pytlidar)

say() { echo "[install.sh] $*"; }

wants() {
    local w
    for w in "${WHICH[@]}"; do [ "$w" = "$1" ] && return 0; done
    return 1
}

apt_install() {
    local pkgs=("$@") missing=() p
    for p in "${pkgs[@]}"; do
        dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
    done
    if [ ${#missing[@]} -eq 0 ]; then
        say "apt: ${pkgs[*]} already installed"
        return 0
    fi
    local SUDO=""
    [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null && SUDO="sudo"
    say "apt: installing ${missing[*]}"
    if ! DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y "${missing[@]}"; then
        say "apt: install failed, running apt-get update first"
        $SUDO apt-get update
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y "${missing[@]}"
    fi
}

make_venv() {  # dir
    if [ "$FORCE" = "1" ] && [ -d "$1" ]; then
        say "FORCE=1: removing $1"
        rm -rf "$1"
    fi
    if [ ! -x "$1/bin/python" ]; then
        say "creating venv $1 ($("$PYTHON" --version 2>&1))"
        mkdir -p "$(dirname "$1")"
        "$PYTHON" -m venv "$1"
        "$1/bin/python" -m pip install --quiet --upgrade pip
    else
        say "venv $1 exists"
    fi
}

install_pcskeletor() {
    local V="$PEERS/pc-skeletor/venv"
    if [ "$FORCE" != "1" ] && [ -x "$V/bin/python" ] && "$V/bin/python" -c "import pc_skeletor" 2>/dev/null; then
        say "pc-skeletor: already installed in $V ($("$V/bin/python" -m pip show pc-skeletor 2>/dev/null | grep ^Version))"
        return 0
    fi
    apt_install gfortran libusb-1.0-0
    make_venv "$V"
    local PIP=("$V/bin/python" -m pip install --quiet)
    say "pc-skeletor: pip install runtime deps"
    "${PIP[@]}" numpy scipy open3d robust-laplacian networkx tqdm matplotlib imageio wget \
        scikit-learn wheel "setuptools<65"
    say "pc-skeletor: pip install --no-build-isolation mistree==1.2.2"
    "${PIP[@]}" --no-build-isolation mistree==1.2.2
    say "pc-skeletor: pip install --no-deps pc-skeletor==1.0.0"
    "${PIP[@]}" --no-deps pc-skeletor==1.0.0
    "$V/bin/python" -c "import pc_skeletor, open3d, mistree; print('[install.sh] pc-skeletor: import ok, open3d', open3d.__version__)"
    "$V/bin/python" -m pip freeze > "$PEERS/pc-skeletor/freeze.txt"
    say "pc-skeletor: package versions in $PEERS/pc-skeletor/freeze.txt"
}

install_pytlidar() {
    local V="$PEERS/pytlidar/venv"
    if [ "$FORCE" != "1" ] && [ -x "$V/bin/python" ] && "$V/bin/python" -c "import PyTLidar" 2>/dev/null; then
        say "pytlidar: already installed in $V ($("$V/bin/python" -m pip show pytlidar 2>/dev/null | grep ^Version))"
        return 0
    fi
    make_venv "$V"
    say "pytlidar: pip install pytlidar==$PYTLIDAR_VERSION"
    "$V/bin/python" -m pip install --quiet "pytlidar==$PYTLIDAR_VERSION"
    "$V/bin/python" -c "import PyTLidar; print('[install.sh] pytlidar: import ok')"
    "$V/bin/python" -m pip freeze > "$PEERS/pytlidar/freeze.txt"
    say "pytlidar: package versions in $PEERS/pytlidar/freeze.txt"
    # numba compiles PyTLidar's kernels on first use (about a minute) and caches them in
    # site-packages: do it now, on a small generated Y of tubes, so no timing includes it
    say "pytlidar: warming numba's cache (about a minute)"
    local W
    W="$(mktemp -d)"
    "$V/bin/python" - "$W/y.npy" <<'PY'
import sys
import numpy as np
rng = np.random.default_rng(0)
def tube(a, b, r, n):
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = (b - a) / np.linalg.norm(b - a)
    u = np.cross(d, [1.0, 0, 0] if abs(d[0]) < 0.9 else [0, 1.0, 0]); u /= np.linalg.norm(u)
    v = np.cross(d, u)
    t, phi = rng.random(n), rng.random(n) * 2 * np.pi
    return a + t[:, None] * (b - a) + r * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
pts = np.vstack([tube([0, 0, 0], [0, 0, -150], 1.0, 4000), tube([0, 0, -60], [30, 0, -90], 0.6, 1200)])
np.save(sys.argv[1], pts)
PY
    if "$V/bin/python" "$HERE/run_pytlidar.py" "$W/y.npy" "$W/y.json" >/dev/null 2>"$W/err"; then
        say "pytlidar: numba cache warm"
    else
        say "pytlidar: warm-up run failed (not fatal; the first real run compiles instead):"
        tail -n 5 "$W/err"
    fi
    rm -rf "$W"
}

say "peer environments under $PEERS"
wants pc-skeletor && install_pcskeletor
wants pytlidar && install_pytlidar
say "done: $(ls -d "$PEERS"/*/venv 2>/dev/null | tr '\n' ' ')"
