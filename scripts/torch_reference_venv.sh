#!/usr/bin/env bash
# Creates (once) a throwaway Python venv with PyTorch, used only to record the SAC/TQC update
# fixture (scripts/record_sac_reference.py -> crates/learn/src/sac/torch_reference.json).
# Nothing here is needed to build or test the Rust crates. PyPI's Linux torch wheel pulls the
# CUDA runtime packages (~3 GB); the recording itself runs on the CPU.
#
# Usage: "$(scripts/torch_reference_venv.sh)" scripts/record_sac_reference.py
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv-torch"
pins=(torch==2.15.0 numpy==2.4.6)
stamp="$venv/.dynagoal-pins"
if [[ ! -f "$stamp" || "$(cat "$stamp")" != "${pins[*]}" ]]; then
  "${PYTHON:-python3}" -m venv "$venv" >&2
  "$venv/bin/pip" install --quiet "${pins[@]}" >&2
  echo "${pins[*]}" > "$stamp"
fi
echo "$venv/bin/python"
