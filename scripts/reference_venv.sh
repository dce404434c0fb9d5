#!/usr/bin/env bash
# Creates (once) a throwaway Python venv with the real Gymnasium-Robotics Fetch envs, used only to
# record the golden trajectories in crates/envs/tests/golden/ and to benchmark the Python env.
# Nothing here is needed to build or test the Rust crates.
#
# Usage: scripts/reference_venv.sh            -> prints the venv's python path on stdout
#        "$(scripts/reference_venv.sh)" scripts/record_golden.py
#
# Idempotent: a stamp file inside the venv records a finished install of exactly the pinned set
# below; if the stamp matches, nothing is downloaded. Delete .venv-reference/ to start over.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv-reference"
python="${PYTHON:-python3}"

# mujoco and gymnasium-robotics are the versions the Rust port targets; the rest is what pip
# resolved for them (Python 3.11, x86_64) when the fixtures were recorded, pinned for reproducibility.
pins=(
  mujoco==3.17.0
  gymnasium-robotics==1.4.2
  gymnasium==1.4.0
  numpy==2.4.6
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
pinned_venv reference "$venv" "$python" "import mujoco, gymnasium_robotics; assert mujoco.__version__ == '3.17.0', mujoco.__version__" "${pins[@]}"
