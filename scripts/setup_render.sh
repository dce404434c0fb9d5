#!/usr/bin/env bash
# Makes headless rendering (dynagoal eval --video, dynagoal env render) possible: libEGL (glvnd)
# with Mesa's EGL driver and software rasteriser, from Debian packages. MuJoCo's renderer runs on
# the OpenGL context dynagoal makes through EGL; nothing is linked at build time, so without these
# packages everything except rendering still works.
# Idempotent: does nothing when the libraries are there. Installs with apt-get as root (or with
# passwordless sudo); otherwise says what to install. --require: fail when they are missing.
set -euo pipefail
packages="libegl1 libegl-mesa0 libgl1-mesa-dri"  # keep in sync with dynagoal_envs::render::RENDER_PACKAGES

present() {
  local cache
  cache=$(ldconfig -p 2>/dev/null || true)
  grep -q 'libEGL\.so\.1 ' <<<"$cache" && grep -q 'libEGL_mesa\.so\.0 ' <<<"$cache"
}
present && exit 0

install() { # [sudo]
  echo "setup: installing $packages for headless rendering" >&2
  "$@" apt-get update -qq >&2
  DEBIAN_FRONTEND=noninteractive "$@" apt-get install -y -qq --no-install-recommends $packages >&2
}
if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
  install
elif command -v apt-get >/dev/null && command -v sudo >/dev/null && sudo -n true 2>/dev/null; then
  install sudo
fi
present && exit 0
echo "setup: videos need $packages (apt-get install $packages); everything else works without them" >&2
[ "${1:-}" = "--require" ] && exit 1
exit 0
