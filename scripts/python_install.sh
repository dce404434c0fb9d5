#!/usr/bin/env bash
# Installs the Python package `dynagoal` (crates/python) into the active Python environment:
#   scripts/python_install.sh            # uses `python3` (the active venv's, if any)
#   PYTHON=/path/to/python scripts/python_install.sh
# It fetches MuJoCo and the models once (scripts/setup.sh), copies libmujoco.so and the models
# into the package (dynagoal/_vendor/, git-ignored) so the wheel carries them and finds them
# wherever it is installed, then builds and installs the wheel with pip (maturin backend).
# Extra arguments go to pip (e.g. --no-build-isolation when maturin is installed already).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
python="${PYTHON:-python3}"
"$root/scripts/setup.sh"
vendor="$root/crates/python/python/dynagoal/_vendor"
rm -rf "$vendor"
mkdir -p "$vendor/lib"
cp "$root"/.deps/mujoco-3.17.0-fetched-by-scripts-setup.sh/lib/libmujoco.so.3.17.0 "$vendor/lib/"
cp -r "$root/.deps/assets" "$vendor/assets"
# maturin's pip backend runs the `maturin` executable: the one beside this Python comes first.
bin="$("$python" -c 'import os, sys; print(os.path.dirname(sys.executable))')"
PATH="$bin:$PATH" "$python" -m pip install --quiet --disable-pip-version-check "$@" "$root/crates/python"
