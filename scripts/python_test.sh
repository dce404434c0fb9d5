#!/usr/bin/env bash
# The Python tier of `./dynagoal test`: the package's pytest suite (crates/python/tests) in its
# own venv, .venv-python/ (scripts/python_venv.sh: created once, then reused), after building
# and installing the package there (scripts/python_install.sh). Exits non-zero when a test fails.
# stable-baselines3 is not in that venv (torch is a ~3 GB install): test_sb3.py skips there.
#   scripts/python_test.sh --sb3   the stable-baselines3 tier instead: test_sb3.py in the torch venv
#                                  (.venv-torch/, scripts/torch_reference_venv.sh; CI runs it too)
# Other arguments go to pytest (e.g. -k vector).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
tests=(crates/python/tests)
if [ "${1:-}" = "--sb3" ]; then
  shift
  python="$("$root/scripts/torch_reference_venv.sh")"
  tests=(crates/python/tests/test_sb3.py)
else
  python="$("$root/scripts/python_venv.sh")"
fi
echo "python tests: building and installing the dynagoal package into $(dirname "$(dirname "$python")")" >&2
PYTHON="$python" "$root/scripts/python_install.sh" --no-build-isolation
cd "$root"
# Gymnasium warns about every -v4 id (out of date) and every unbounded Box; both are by design.
exec "$python" -m pytest -q -p no:cacheprovider -W ignore::DeprecationWarning \
  -W "ignore:.*infinity:UserWarning" "${tests[@]}" "$@"
