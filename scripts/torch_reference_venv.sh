#!/usr/bin/env bash
# Creates (once) a throwaway Python venv with PyTorch and stable-baselines3, used only to record
# the SAC/TQC update fixture (scripts/record_sac_reference.py ->
# crates/learn/src/sac/torch_reference.json) and to time stable-baselines3 beside dynagoal
# (`dynagoal bench train --sb3 "$(scripts/torch_reference_venv.sh)"`, scripts/bench_sb3.py).
# It is also the venv of the Python package's stable-baselines3 test tier (`scripts/python_test.sh
# --sb3`, which CI runs), hence pytest and maturin. Nothing here is needed by the Rust crates. PyPI's Linux torch wheel pulls the
# CUDA runtime packages (~3 GB); the recording itself runs on the CPU.
#
# Usage: "$(scripts/torch_reference_venv.sh)" scripts/record_sac_reference.py
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv-torch"
# mujoco, gymnasium and gymnasium-robotics as in scripts/reference_venv.sh (the versions the Rust
# port targets).
pins=(torch==2.15.0 numpy==2.4.6 stable-baselines3==2.9.2 sb3-contrib==2.9.2 gymnasium==1.4.0
  gymnasium-robotics==1.4.2 mujoco==3.17.0 pytest==9.2.0 maturin==1.16.0)
# shellcheck source=scripts/pinned_venv.sh
. "$root/scripts/pinned_venv.sh"
pinned_venv torch "$venv" "${PYTHON:-python3}" "import torch, stable_baselines3" "${pins[@]}"
