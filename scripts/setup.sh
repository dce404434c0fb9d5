#!/usr/bin/env bash
# Fetches what dynagoal needs outside Cargo, once: MuJoCo 3.17.0's libmujoco.so from the PyPI
# wheel `mujoco==3.17.0`, the Fetch models and meshes and the PointMaze ball from
# `gymnasium-robotics==1.4.2`, and the Ant model (AntMaze's robot) from `gymnasium==1.4.0`.
# Idempotent: a stamp file records a finished set-up; wheels are checked against pinned sha256.
# Nothing third-party is committed; everything lands in .deps/ (git-ignored).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
deps="$root/.deps"
stamp="$deps/.setup-v4"
[ -f "$stamp" ] && exit 0

mujoco_version=3.17.0
mujoco_wheel_sha256=d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874
robotics_version=1.4.2
robotics_wheel_sha256=a1743530431cb377e6b3b956d284bc96436fc68bac1648ef205054c178e7dc4b
gymnasium_version=1.4.0
gymnasium_wheel_sha256=1cb947c59e7c72d8eabb2c2274c00cd20948e69f8452a9ef4092223be24fdf0e

# The MuJoCo library comes from the Linux x86-64 wheel; on anything else it would fail later, at
# link time, with a message about the wrong ELF class.
platform="$(uname -sm)"
if [ "$platform" != "Linux x86_64" ]; then
  echo "setup: dynagoal fetches MuJoCo for Linux x86-64 only, and this machine is $platform;" \
    "run it on a Linux x86-64 machine (the Rust crates themselves build for other targets)" >&2
  exit 1
fi

python="${PYTHON:-python3}"
command -v "$python" >/dev/null || { echo "setup: python3 with pip is needed to fetch MuJoCo (apt-get install python3-pip)" >&2; exit 1; }

wheels="$deps/wheels"
mkdir -p "$wheels"

fetch_wheel() { # name==version sha256 [extra pip args]
  local spec="$1" sha="$2"; shift 2
  local existing
  existing=$(ls "$wheels"/"${spec%%==*}"-"${spec##*==}"-*.whl 2>/dev/null | head -n1 || true)
  if [ -z "$existing" ]; then
    echo "setup: downloading $spec from PyPI" >&2
    "$python" -m pip download --quiet --no-deps --only-binary=:all: -d "$wheels" "$@" "$spec" >&2
    existing=$(ls "$wheels"/"${spec%%==*}"-"${spec##*==}"-*.whl | head -n1)
  fi
  local got
  got=$(sha256sum "$existing" | cut -d' ' -f1)
  if [ "$got" != "$sha" ]; then
    echo "setup: $existing has sha256 $got, expected $sha; delete it and rerun" >&2
    exit 1
  fi
  echo "$existing"
}

mujoco_wheel=$(fetch_wheel "mujoco==$mujoco_version" "$mujoco_wheel_sha256" \
  --platform manylinux_2_28_x86_64 --python-version 3.11 --implementation cp)
robotics_wheel=$(fetch_wheel "gymnasium_robotics==$robotics_version" "$robotics_wheel_sha256")
gymnasium_wheel=$(fetch_wheel "gymnasium==$gymnasium_version" "$gymnasium_wheel_sha256")

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$python" - "$mujoco_wheel" "$robotics_wheel" "$gymnasium_wheel" "$tmp" <<'PY'
import os, sys, zipfile
mujoco_wheel, robotics_wheel, gymnasium_wheel, out = sys.argv[1:]
with zipfile.ZipFile(mujoco_wheel) as z:
    z.extract("mujoco/libmujoco.so.3.17.0", out)
prefix = "gymnasium_robotics/envs/assets/"
keep = ("fetch/", "point/", "stls/fetch/", "textures/", "LICENSE.md")
with zipfile.ZipFile(robotics_wheel) as z:
    for name in z.namelist():
        if name.startswith(prefix) and name[len(prefix):].startswith(keep):
            z.extract(name, out)
# The Ant model lands next to the robotics assets, as assets/ant/ant.xml (+ Gymnasium's licence).
ant = os.path.join(out, prefix, "ant")
os.makedirs(ant)
with zipfile.ZipFile(gymnasium_wheel) as z:
    for name, target in [
        ("gymnasium/envs/mujoco/assets/ant.xml", "ant.xml"),
        ("gymnasium-1.4.0.dist-info/licenses/LICENSE", "LICENSE"),
    ]:
        with open(os.path.join(ant, target), "wb") as f:
            f.write(z.read(name))
PY

lib="$deps/mujoco-$mujoco_version-fetched-by-scripts-setup.sh/lib"  # the name shows up in build errors before set-up
rm -rf "$deps"/mujoco-* "$deps/assets"
mkdir -p "$lib"
mv "$tmp/mujoco/libmujoco.so.$mujoco_version" "$lib/"
ln -s "libmujoco.so.$mujoco_version" "$lib/libmujoco.so"
mv "$tmp/gymnasium_robotics/envs/assets" "$deps/assets"
touch "$stamp"
echo "setup: MuJoCo $mujoco_version, the Fetch assets, the point mass and the Ant model are in $deps" >&2
"$root/scripts/setup_render.sh"  # libEGL + Mesa for videos; never fatal here
