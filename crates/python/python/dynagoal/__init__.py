"""dynagoal for Python: every registered id as the Gymnasium env ``dynagoal/<ID>``, a vector env
stepping on Rust threads, the trainer (on dynagoal's envs or your own GoalEnv) and saved policies.

    import gymnasium as gym
    import dynagoal

    gym.register_envs(dynagoal)  # registration happens on import; this makes it explicit
    env = gym.make("dynagoal/FetchPush-v4", render_mode="rgb_array")
    envs = gym.make_vec("dynagoal/FetchPush-v4", num_envs=8)  # stepped on Rust threads
    run = dynagoal.train(env="FetchReach-v4", epochs=5)     # or env=<a GoalEnv callable>
    action, _ = dynagoal.load_policy(run.run_dir).predict(observation)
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
from dynagoal.policy import Policy, load_policy
from dynagoal.training import RewardForm, Run, train
from dynagoal.vector import DynagoalVectorEnv

__all__ = [
    "DynagoalGoalEnv",
    "DynagoalVectorEnv",
    "Policy",
    "RewardForm",
    "Run",
    "load_policy",
    "register_envs",
    "registered_ids",
    "train",
]

register_envs()
