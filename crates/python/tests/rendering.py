"""Whether this machine renders offscreen (libEGL + Mesa, scripts/setup_render.sh): the render
checks run only where it does."""

from __future__ import annotations

import gymnasium as gym

import dynagoal  # noqa: F401  (registers dynagoal/<ID>)


def can_render() -> bool:
    try:
        env = gym.make("dynagoal/FetchReach-v4", render_mode="rgb_array", width=32, height=32)
        env.reset(seed=0)
        env.render()
        env.close()
        return True
    except RuntimeError:
        return False
