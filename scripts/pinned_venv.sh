# Sourced by the venv scripts (python_venv.sh, reference_venv.sh, torch_reference_venv.sh): one way to keep a venv at a
# pinned set of packages.
#
# pinned_venv NAME VENV PYTHON CHECK PIN...
#   Creates VENV with PYTHON if missing, installs the PINs unless the stamp file inside VENV
#   already records exactly them, runs CHECK (a Python snippet, or "" for none) after an
#   install, and prints VENV's python on stdout; progress goes to stderr, prefixed with NAME.
pinned_venv() {
  local name="$1" venv="$2" python="$3" check="$4"
  shift 4
  local stamp="$venv/.$name-stamp"
  local want
  want="$(printf '%s\n' "$@")"
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x "$venv/bin/python" ]; then
    echo "$venv/bin/python"
    return 0
  fi
  command -v "$python" >/dev/null || { echo "$name: $python not found" >&2; return 1; }
  if [ ! -x "$venv/bin/python" ]; then
    echo "$name: creating $venv" >&2
    "$python" -m venv "$venv" >&2
  fi
  echo "$name: installing $*" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$@" >&2
  if [ -n "$check" ]; then
    "$venv/bin/python" -W ignore -c "$check" >&2
  fi
  printf '%s\n' "$want" >"$stamp"
  echo "$venv/bin/python"
}
