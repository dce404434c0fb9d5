"""Where the installed package finds MuJoCo's models: the copy the wheel carries
(dynagoal/_vendor/assets, put there by scripts/python_install.sh), else DYNAGOAL_ASSETS_DIR.
MuJoCo's library itself is found by the extension's rpath ($ORIGIN/_vendor/lib)."""

from __future__ import annotations

import os
from pathlib import Path

_VENDOR = Path(__file__).resolve().parent / "_vendor"


def assets_dir() -> str:
    override = os.environ.get("DYNAGOAL_ASSETS_DIR")
    if override:
        return override
    bundled = _VENDOR / "assets"
    if bundled.is_dir():
        return str(bundled)
    raise RuntimeError(
        "dynagoal's MuJoCo models are missing from this install; install the package with "
        "scripts/python_install.sh (it bundles them), or point DYNAGOAL_ASSETS_DIR at .deps/assets"
    )
