"""Your own Gymnasium GoalEnv trained by dynagoal's Rust trainer: a 2-D point that reaches goals,
written in Python, trained with HER (DDPG) in seconds.

    scripts/python_install.sh            # once: builds and installs the package
    python examples/python_own_env.py [RUN_DIR]
"""

import shutil
import sys

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import dynagoal


class PointReach(gym.Env):
    """Gymnasium-Robotics' GoalEnv layout: a Dict observation with observation, achieved_goal
    and desired_goal; a batched compute_reward; success in info["is_success"]."""

    def __init__(self):
        box = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {"observation": box, "achieved_goal": box, "desired_goal": box}
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def _obs(self):
        p = self.position.copy()
        return {"observation": p, "achieved_goal": p.copy(), "desired_goal": self.goal.copy()}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position = self.np_random.uniform(-0.1, 0.1, 2)
        self.goal = self.np_random.uniform(-1.0, 1.0, 2)  # a curriculum sets env.goal
        return self._obs(), {}

    def step(self, action):
        self.position = np.clip(self.position + 0.2 * np.clip(action, -1, 1), -1, 1)
        reward = float(self.compute_reward(self.position, self.goal, {}))
        return self._obs(), reward, False, False, {"is_success": float(reward == 0.0)}

    def compute_reward(self, achieved_goal, desired_goal, info):  # batched over leading dims
        return -(np.linalg.norm(achieved_goal - desired_goal, axis=-1) > 0.15).astype(float)


gym.register("PointReachPython-v0", entry_point=PointReach, max_episode_steps=20)

run_dir = sys.argv[1] if len(sys.argv) > 1 else "runs/python-own-env-example"
shutil.rmtree(run_dir, ignore_errors=True)
# HER relabels with the env's compute_reward, one call per batch; declare its form instead
# (reward=dynagoal.RewardForm("sparse_negative", 0.15)) to have Rust compute it. Every goal
# source works: goals="ddf", "mega" or "omega" set the episode's goal through env.goal.
run = dynagoal.train(env=lambda: gym.make("PointReachPython-v0"), goals="env",
                     preset="point_reach", seed=0, run_dir=run_dir)
print("final test success:", run.summary["final_test_success"])
