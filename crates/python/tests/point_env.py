"""A tiny pure-Python GoalEnv for the trainer's tests: PointReach-v0 (crates/core/src/point.rs)
written as a Gymnasium-Robotics-style GoalEnv, registered as ``PointReachPy-v0``."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

THRESHOLD = 0.15
STEP_SCALE = 0.2


class PointReachEnv(gym.Env):
    """A point in [-1, 1]^2 moves by at most STEP_SCALE per axis per step towards a goal; the
    reward is -1 until it is within THRESHOLD, then 0 (Fetch's form)."""

    metadata = {"render_modes": []}

    def __init__(self) -> None:
        def box() -> spaces.Box:
            return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float64)

        self.observation_space = spaces.Dict(
            {"observation": box(), "achieved_goal": box(), "desired_goal": box()}
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.position = np.zeros(2)
        self.goal = np.zeros(2)

    def _observation(self) -> dict[str, np.ndarray]:
        return {
            "observation": self.position.copy(),
            "achieved_goal": self.position.copy(),
            "desired_goal": self.goal.copy(),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.position = self.np_random.uniform(-0.1, 0.1, size=2)
        self.goal = self.np_random.uniform(-1.0, 1.0, size=2)
        return self._observation(), {}

    def step(self, action: np.ndarray):
        move = STEP_SCALE * np.clip(action, -1.0, 1.0)
        self.position = np.clip(self.position + move, -1.0, 1.0)
        observation = self._observation()
        reward = float(self.compute_reward(self.position, self.goal, {}))
        return observation, reward, False, False, {"is_success": float(reward == 0.0)}

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(distance > THRESHOLD).astype(np.float64)


ID = "PointReachPy-v0"
if ID not in gym.registry:
    gym.register(ID, entry_point=PointReachEnv, max_episode_steps=20)


def make() -> gym.Env:
    return gym.make(ID)
