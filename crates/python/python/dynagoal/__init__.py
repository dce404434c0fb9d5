"""dynagoal's goal envs for Python: every registered id as the Gymnasium env ``dynagoal/<ID>``.

    import gymnasium as gym
    import dynagoal

    gym.register_envs(dynagoal)  # registration happens on import; this makes it explicit
    env = gym.make("dynagoal/FetchPush-v4", render_mode="rgb_array")
    envs = gym.make_vec("dynagoal/FetchPush-v4", num_envs=8)  # stepped on Rust threads
"""

from __future__ import annotations

try:
    from dynagoal import _dynagoal
except ImportError as error:  # the extension is there but its MuJoCo library is not
    if "libmujoco" in str(error):
        raise ImportError(
            f"{error}; this dynagoal install lacks the MuJoCo library it bundles: reinstall it "
            "with scripts/python_install.sh"
        ) from error
    raise

from dynagoal.envs import DynagoalGoalEnv, registered_ids, register_envs
from dynagoal.vector import DynagoalVectorEnv

__all__ = [
    "DynagoalGoalEnv",
    "DynagoalVectorEnv",
    "register_envs",
    "registered_ids",
]

register_envs()
