#!/usr/bin/env bash
# Creates (once) the venv the Python tests run in, .venv-python/ (git-ignored): Gymnasium,
# gymnasium-robotics with the MuJoCo it targets (the parity and benchmark baseline), NumPy,
# pytest and maturin, at pinned versions. Idempotent: a stamp file records the installed set.
# stable-baselines3 (and torch) are not installed here: too large for CI; its tests skip.
#
# Usage: scripts/python_venv.sh   -> prints the venv's python path on stdout
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv-python"
python="${PYTHON:-python3}"

# The first five are what the package and its tests use; the rest is what pip resolved for them
# (Python 3.11, x86_64), pinned so a cached venv and a fresh one agree. mujoco stays at 3.17.0:
# gymnasium-robotics 1.4.2 fails with mujoco 4.x, and the Rust port targets 3.17.0.
pins=(
  gymnasium==1.4.0
  gymnasium-robotics==1.4.2
  mujoco==3.17.0
  numpy==2.4.6
  pytest==9.2.0
  maturin==1.16.0
  absl-py==2.5.1
  cloudpickle==3.1.3
  etils==1.15.0
  Farama-Notifications==0.0.6
  fsspec==2026.9.0
  glfw==2.11.0
  ImageIO==2.38.2
  Jinja2==3.1.6
  MarkupSafe==3.0.4
  packaging==26.4
  pettingzoo==1.27.0
  pillow==13.0.0
  PyOpenGL==3.1.10
  typing_extensions==4.16.0
  websockets==17.4
  zipp==4.1.2
)
# shellcheck source=scripts/pinned_venv.sh
. "$root/scripts/pinned_venv.sh"
pinned_venv python "$venv" "$python" "" "${pins[@]}"
