#!/usr/bin/env bash
# The Python tier of `./dynagoal test`: the package's pytest suite (crates/python/tests) in its
# own venv, .venv-python/ (scripts/python_venv.sh: created once, then reused), after building
# and installing the package there (scripts/python_install.sh). Exits non-zero when a test fails.
# stable-baselines3 is not in that venv (torch is too large for CI): its tests report as skipped.
# Arguments go to pytest (e.g. -k vector).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
python="$("$root/scripts/python_venv.sh")"
echo "python tests: building and installing the dynagoal package into $root/.venv-python" >&2
PYTHON="$python" "$root/scripts/python_install.sh" --no-build-isolation
cd "$root"
# Gymnasium warns about every -v4 id (out of date) and every unbounded Box; both are by design.
exec "$python" -m pytest -q -p no:cacheprovider -W ignore::DeprecationWarning \
  -W "ignore:.*infinity:UserWarning" crates/python/tests "$@"
