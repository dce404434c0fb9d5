"""dynagoal's envs as Gymnasium GoalEnvs, with Gymnasium-Robotics' spaces, info keys and
batched ``compute_reward`` / ``compute_terminated`` / ``compute_truncated``.

Everything an env does (physics, sampling, rewards, success, termination) is the Rust env's;
this module converts arguments and results and checks their shapes and types.
"""

from __future__ import annotations

import json
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dynagoal import _dynagoal
from dynagoal._paths import assets_dir

NAMESPACE = "dynagoal"

#: Reset options dynagoal takes beyond Gymnasium's: an explicit goal, and the task's free
#: initial position (the object's xy for Fetch tasks with an object, the robot's xy in mazes).
RESET_OPTIONS = ("goal", "initial_xy")


def registered_ids() -> list[str]:
    """Every env id, without the ``dynagoal/`` namespace (e.g. ``FetchPush-v4``)."""
    return list(_dynagoal.registered_ids())


def register_envs() -> None:
    """Registers every id as ``dynagoal/<ID>`` (done on import; idempotent), each with its
    time limit and the Rust vector env as its ``vector_entry_point``."""
    for env_id in _dynagoal.registered_ids():
        full_id = f"{NAMESPACE}/{env_id}"
        if full_id in gym.registry:
            continue
        gym.register(
            id=full_id,
            entry_point="dynagoal.envs:DynagoalGoalEnv",
            vector_entry_point="dynagoal.vector:DynagoalVectorEnv",
            max_episode_steps=_dynagoal.registered_max_episode_steps(env_id),
            kwargs={"env_id": env_id},
        )


def kwargs_json(kwargs: dict[str, Any]) -> str:
    """Gymnasium's env kwargs as the JSON the Rust side reads (NumPy scalars and arrays in a
    ``maze_map`` included); unknown keys are refused there, by name."""

    def plain(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            return value.tolist()
        if isinstance(value, np.generic):
            return value.item()
        raise TypeError(f"env kwarg value {value!r} of type {type(value).__name__} is not JSON")

    return json.dumps(kwargs, default=plain)


def spaces_for(spec: dict[str, Any]) -> tuple[spaces.Dict, spaces.Box]:
    """Gymnasium-Robotics' spaces: float64 unbounded goal-dict boxes, a float32 action box."""
    goal = spec["goal_dim"]
    observation_space = spaces.Dict(
        {
            "observation": spaces.Box(
                -np.inf, np.inf, shape=(spec["observation_dim"],), dtype="float64"
            ),
            "achieved_goal": spaces.Box(-np.inf, np.inf, shape=(goal,), dtype="float64"),
            "desired_goal": spaces.Box(-np.inf, np.inf, shape=(goal,), dtype="float64"),
        }
    )
    action_space = spaces.Box(
        spec["action_low"], spec["action_high"], shape=(spec["action_dim"],), dtype="float32"
    )
    return observation_space, action_space


def success_key(env_id: str) -> str:
    """Gymnasium-Robotics' info key: ``is_success`` (a float32 0/1) for Fetch, ``success`` (a
    bool) for the mazes."""
    return "success" if env_id.startswith(("AntMaze_", "PointMaze_")) else "is_success"


def success_value(key: str, success: bool) -> Any:
    return np.float32(success) if key == "is_success" else bool(success)


def as_action(action: Any, shape: tuple[int, ...], env_id: str) -> np.ndarray:
    """``action`` as a C-contiguous float32 array of ``shape``, or a TypeError / ValueError that
    names what was given and what the env takes."""
    array = np.asarray(action)
    if array.dtype.kind not in "fiu":
        raise TypeError(
            f"{env_id} takes actions of real numbers, shape {shape}, "
            f"but got an array of dtype {array.dtype}"
        )
    if array.shape != shape:
        raise ValueError(
            f"{env_id} takes actions of shape {shape}, but got shape {array.shape}"
        )
    return np.ascontiguousarray(array, dtype=np.float32)


def goal_rows(
    achieved_goal: Any, desired_goal: Any, goal_dim: int, env_id: str
) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """Broadcasts two goal batches of shape ``(..., goal_dim)`` into C-contiguous rows."""
    achieved, desired = np.broadcast_arrays(
        np.asarray(achieved_goal, dtype=np.float64), np.asarray(desired_goal, dtype=np.float64)
    )
    if achieved.ndim == 0 or achieved.shape[-1] != goal_dim:
        raise ValueError(
            f"{env_id} goals have {goal_dim} values (shape (..., {goal_dim})), "
            f"but got shapes {np.shape(achieved_goal)} and {np.shape(desired_goal)}"
        )
    batch = achieved.shape[:-1]
    rows = (int(np.prod(batch)), goal_dim)
    return (
        np.ascontiguousarray(achieved.reshape(rows)),
        np.ascontiguousarray(desired.reshape(rows)),
        batch,
    )


def unbatch(values: np.ndarray, batch: tuple[int, ...]) -> Any:
    """Rows back to the goals' leading shape; a single goal pair gives a NumPy scalar, as
    Gymnasium-Robotics' ``compute_reward`` does."""
    shaped = values.reshape(batch)
    return shaped[()] if batch == () else shaped


class DynagoalGoalEnv(gym.Env):
    """One dynagoal env as a Gymnasium-Robotics GoalEnv (use ``gym.make("dynagoal/<ID>")``).

    ``render_mode="rgb_array"`` renders ``width`` x ``height`` frames with MuJoCo's offscreen
    renderer (needs libEGL; scripts/setup_render.sh). The time limit is Gymnasium's
    ``TimeLimit`` wrapper, as for Gymnasium-Robotics' envs: the env itself never truncates.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        env_id: str,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        **kwargs: Any,
    ) -> None:
        renderable = env_id != "PointReach-v0"
        if render_mode is not None and (render_mode != "rgb_array" or not renderable):
            modes = ["rgb_array"] if renderable else []
            raise ValueError(f"{env_id} renders in modes {modes}, not {render_mode!r}")
        self.env_id = env_id
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self._env = _dynagoal.Env(
            env_id, kwargs_json(kwargs), assets_dir(), render_mode is not None
        )
        self._spec = dict(self._env.spec())
        self.observation_space, self.action_space = spaces_for(self._spec)
        self.metadata = {
            "render_modes": ["rgb_array"] if renderable else [],
            "render_fps": int(round(1.0 / self._spec["dt"])),
        }
        self._success_key = success_key(env_id)
        self.goal: np.ndarray | None = None

    @property
    def dynagoal_spec(self) -> dict[str, Any]:
        """The Rust env's spec: dimensions, time limit, dt, reward shape and threshold."""
        return dict(self._spec)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(
                f"unknown reset options {unknown}; {self.env_id} takes {list(RESET_OPTIONS)}"
            )
        goal = options.get("goal")
        initial_xy = options.get("initial_xy")
        observation, achieved, desired, success = self._env.reset(
            seed,
            None if goal is None else [float(v) for v in np.asarray(goal, dtype=np.float64)],
            None if initial_xy is None else tuple(float(v) for v in initial_xy),
        )
        self.goal = desired
        info = {} if self._success_key == "is_success" else {"success": bool(success)}
        return self._observation(observation, achieved, desired), info

    def step(
        self, action: Any
    ) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        action = as_action(action, self.action_space.shape, self.env_id)
        observation, achieved, desired, reward, terminated, _, success = self._env.step(action)
        info = {self._success_key: success_value(self._success_key, success)}
        return self._observation(observation, achieved, desired), reward, terminated, False, info

    def set_goal(self, goal: Any) -> dict[str, np.ndarray]:
        """Replaces the episode's goal (a curriculum's goal); returns the new observation."""
        observation, achieved, desired = self._env.set_goal(
            [float(v) for v in np.asarray(goal, dtype=np.float64).reshape(-1)]
        )
        self.goal = desired
        return self._observation(observation, achieved, desired)

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode is None:
            gym.logger.warn(
                f"render() was called on {self.env_id} without a render mode; "
                'make it with render_mode="rgb_array"'
            )
            return None
        return self._env.render(self.width, self.height)

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """Rewards of goal pairs of shape ``(..., goal_dim)``; shape ``(...)``."""
        rewards, _, _ = self._goal_functions(achieved_goal, desired_goal)
        return rewards

    def compute_terminated(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """Whether each goal pair ends the episode (mazes with ``continuing_task=False``)."""
        _, _, terminated = self._goal_functions(achieved_goal, desired_goal)
        return terminated

    def compute_truncated(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """Never from goals: the time limit is Gymnasium's ``TimeLimit`` wrapper."""
        _, _, batch = goal_rows(achieved_goal, desired_goal, self._spec["goal_dim"], self.env_id)
        return unbatch(np.zeros(int(np.prod(batch)), dtype=bool), batch)

    def _goal_functions(self, achieved_goal: Any, desired_goal: Any) -> tuple[Any, Any, Any]:
        achieved, desired, batch = goal_rows(
            achieved_goal, desired_goal, self._spec["goal_dim"], self.env_id
        )
        rewards, successes, terminated = self._env.goal_functions(achieved, desired)
        return unbatch(rewards, batch), unbatch(successes, batch), unbatch(terminated, batch)

    @staticmethod
    def _observation(
        observation: np.ndarray, achieved: np.ndarray, desired: np.ndarray
    ) -> dict[str, np.ndarray]:
        return {"observation": observation, "achieved_goal": achieved, "desired_goal": desired}
