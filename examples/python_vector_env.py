"""dynagoal from Python: one env through Gymnasium, then 8 envs stepped on Rust threads.

    scripts/python_install.sh            # once: builds and installs the package
    python examples/python_vector_env.py
"""

import gymnasium as gym
import numpy as np

import dynagoal

gym.register_envs(dynagoal)

env = gym.make("dynagoal/FetchPush-v4")  # render_mode="rgb_array" for frames
obs, info = env.reset(seed=0)
for _ in range(50):
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
# HER-style relabelling: rewards of many goal pairs in one call.
rewards = env.unwrapped.compute_reward(
    np.repeat(obs["achieved_goal"][None], 4, 0), np.zeros((4, 3)), {}
)
print("single env: last reward", reward, "is_success", info["is_success"], "batch", rewards)

envs = gym.make_vec("dynagoal/FetchPush-v4", num_envs=8)  # autoreset: next_step
obs, infos = envs.reset(seed=0)
returns = np.zeros(8)
for _ in range(100):
    obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
    returns += rewards
print("vector env: observations", obs["observation"].shape, "mean return", returns.mean())
