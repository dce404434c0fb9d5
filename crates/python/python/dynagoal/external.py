"""Your own GoalEnv, dynagoal's trainer: the Python side of ``dynagoal.train(env=<callable>)``.

The Rust trainer drives a Python GoalEnv through core's ``GoalEnv`` trait
(crates/python/src/external.rs). This module checks the env once, before any training (a Dict
observation space with ``observation`` / ``achieved_goal`` / ``desired_goal``, a float action
box, a time limit, a batched ``compute_reward`` that agrees with ``step``), then hands the Rust
side plain float64 arrays.

HER relabels with the env's own ``compute_reward`` (one call per sampled batch, on a dedicated
env instance that never steps), which must therefore be a pure function of the goals, as
Gymnasium-Robotics' are; or, with ``reward=RewardForm(...)``, with that form computed in Rust
after the first batch showed it agrees with ``compute_reward``.
"""

from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

#: The goal-dict keys of a Gymnasium-Robotics GoalEnv.
GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")
#: The info keys that report success: Fetch's ``is_success``, the mazes' ``success``.
SUCCESS_KEYS = ("is_success", "success")
#: The namespace of the ids runs of Python envs record, apart from dynagoal's registered ids.
ID_PREFIX = "python/"


def env_name(env: gym.Env) -> str:
    spec = getattr(env, "spec", None)
    if spec is not None and getattr(spec, "id", None):
        return str(spec.id)
    return type(env.unwrapped).__name__


def _time_limit(env: gym.Env, name: str) -> int:
    spec = getattr(env, "spec", None)
    steps = getattr(spec, "max_episode_steps", None) if spec is not None else None
    if steps is None:
        try:
            steps = env.get_wrapper_attr("_max_episode_steps")
        except AttributeError:
            steps = None
    if not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(
            f"{name} has no time limit; dynagoal trains on episodes of a fixed maximum length: "
            "register it with max_episode_steps, or wrap it in "
            "gymnasium.wrappers.TimeLimit(env, max_episode_steps=N)"
        )
    return int(steps)


def check_spaces(env: Any) -> dict[str, Any]:
    """The spec of a GoalEnv (dimensions, action bound, time limit, dt), or a TypeError /
    ValueError naming what makes ``env`` something else."""
    if not isinstance(env, gym.Env):
        raise TypeError(
            f"the env callable returned {type(env).__name__}, not a gymnasium.Env; pass a "
            "callable that returns a Gymnasium GoalEnv (e.g. env=lambda: MyGoalEnv())"
        )
    name = env_name(env)
    from dynagoal.envs import DynagoalGoalEnv

    if isinstance(env.unwrapped, DynagoalGoalEnv):
        raise TypeError(
            f"{name} is dynagoal's own env: pass its id, env={env.unwrapped.env_id!r}, and the "
            "trainer steps it in Rust (no Python in the loop)"
        )
    observation_space = env.observation_space
    if not isinstance(observation_space, spaces.Dict) or not set(GOAL_KEYS) <= set(
        observation_space.spaces
    ):
        raise TypeError(
            f"{name} is not a GoalEnv: its observation_space must be a Dict with the keys "
            f"{list(GOAL_KEYS)} (Gymnasium-Robotics' GoalEnv), but it is {observation_space}"
        )
    dims = {}
    for key in GOAL_KEYS:
        space = observation_space.spaces[key]
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise TypeError(
                f"{name}'s observation_space[{key!r}] must be a 1-D Box, but it is {space}"
            )
        dims[key] = space.shape[0]
    if dims["achieved_goal"] != dims["desired_goal"]:
        raise TypeError(
            f"{name}'s achieved_goal and desired_goal spaces differ in size "
            f"({dims['achieved_goal']} and {dims['desired_goal']})"
        )
    action_space = env.action_space
    if (
        not isinstance(action_space, spaces.Box)
        or len(action_space.shape) != 1
        or not np.issubdtype(action_space.dtype, np.floating)
    ):
        raise TypeError(
            f"{name}'s action_space must be a 1-D Box of floats (continuous actions), "
            f"but it is {action_space}"
        )
    low, high = np.asarray(action_space.low), np.asarray(action_space.high)
    bound = float(high.flat[0]) if high.size else 1.0
    if not (
        np.all(np.isfinite(low))
        and np.all(high == bound)
        and np.all(low == -bound)
        and bound > 0
    ):
        raise ValueError(
            f"{name}'s action_space is {action_space}; dynagoal's actors act in [-a, a] in every "
            "dimension: wrap the env in gymnasium.wrappers.RescaleAction(env, -1.0, 1.0)"
        )
    if not callable(getattr(env.unwrapped, "compute_reward", None)):
        raise TypeError(
            f"{name} has no compute_reward(achieved_goal, desired_goal, info): HER relabels "
            "goals with it (a GoalEnv's batched reward function)"
        )
    dt = getattr(env.unwrapped, "dt", None)
    return {
        "observation_dim": dims["observation"],
        "goal_dim": dims["achieved_goal"],
        "action_dim": action_space.shape[0],
        "action_low": -bound,
        "action_high": bound,
        "max_episode_steps": _time_limit(env, name),
        "dt": float(dt) if isinstance(dt, (int, float)) else 0.0,
    }


def batched_rewards(
    compute_reward: Callable[..., Any], achieved: np.ndarray, desired: np.ndarray, name: str
) -> np.ndarray:
    """``compute_reward`` of rows of goal pairs, checked to be one finite reward per pair."""
    rows = achieved.shape[0]
    rewards = np.asarray(compute_reward(achieved, desired, {}))
    if rewards.shape != (rows,):
        raise ValueError(
            f"{name}.compute_reward returned shape {rewards.shape} for {rows} goal pairs (arrays "
            f"of shape {achieved.shape}); a GoalEnv's compute_reward is batched: one reward per "
            f"pair, shape ({rows},)"
        )
    if not np.issubdtype(rewards.dtype, np.number) or not np.all(np.isfinite(rewards)):
        raise ValueError(f"{name}.compute_reward returned non-finite or non-numeric rewards")
    return np.ascontiguousarray(rewards, dtype=np.float64)


class GoalEnvAdapter:
    """One user env as the Rust adapter calls it: plain float64 arrays in and out."""

    def __init__(self, env: gym.Env, spec: dict[str, Any]) -> None:
        self.env = env
        self.name = env_name(env)
        self._spec = spec
        self._action_dtype = env.action_space.dtype
        self._observation: dict[str, np.ndarray] | None = None

    def spec(self) -> dict[str, Any]:
        return dict(self._spec)

    def _arrays(self, observation: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not isinstance(observation, dict) or not set(GOAL_KEYS) <= set(observation):
            raise TypeError(
                f"{self.name} returned an observation of type {type(observation).__name__}, not "
                f"a dict with {list(GOAL_KEYS)}"
            )
        self._observation = {key: np.asarray(observation[key]) for key in GOAL_KEYS}
        return tuple(  # type: ignore[return-value]
            np.ascontiguousarray(self._observation[key], dtype=np.float64).reshape(-1)
            for key in GOAL_KEYS
        )

    def reset(
        self, seed: int | None, goal: list[float] | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        observation, _ = self.env.reset(seed=seed)
        arrays = self._arrays(observation)
        return arrays if goal is None else self.set_goal(goal)

    def set_goal(self, goal: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A curriculum's goal for the episode just reset: the env's own ``set_goal`` if it has
        one, else its ``goal`` attribute (which Gymnasium-Robotics' envs reward and show)."""
        if self._observation is None:
            raise RuntimeError(f"{self.name}: set_goal before reset")
        goal_array = np.asarray(goal, dtype=np.float64)
        unwrapped = self.env.unwrapped
        setter = getattr(unwrapped, "set_goal", None)
        if callable(setter):
            returned = setter(goal_array)
            if isinstance(returned, dict):
                return self._arrays(returned)
        elif hasattr(unwrapped, "goal"):
            current = np.asarray(unwrapped.goal)
            unwrapped.goal = goal_array.astype(current.dtype).reshape(current.shape)
        else:
            raise TypeError(
                f"{self.name} has neither set_goal(goal) nor a goal attribute, so a curriculum "
                "cannot give it goals; goals='env' trains on its own goals"
            )
        observation = dict(self._observation)
        observation["desired_goal"] = goal_array.reshape(self._observation["desired_goal"].shape)
        return self._arrays(observation)

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, bool, bool, bool]:
        observation, reward, terminated, truncated, info = self.env.step(
            action.astype(self._action_dtype)
        )
        arrays = self._arrays(observation)
        success = next((info[key] for key in SUCCESS_KEYS if key in info), None)
        if success is None:
            raise KeyError(
                f"{self.name}'s step info has neither {' nor '.join(SUCCESS_KEYS)}: dynagoal "
                "measures success with it"
            )
        return (*arrays, float(reward), bool(terminated), bool(truncated), bool(success))


class ExternalEnv:
    """What the Rust side trains on: makes checked adapters of ``make_env()``'s envs and holds
    the reward function, a dedicated env's ``compute_reward``."""

    def __init__(self, make_env: Callable[[], gym.Env]) -> None:
        if isinstance(make_env, gym.Env) or not callable(make_env):
            raise TypeError(
                "env must be a registered id or a callable returning a Gymnasium GoalEnv (one env "
                "per rollout thread), e.g. env=lambda: gym.make('FetchReach-v4'); "
                f"got {type(make_env).__name__}"
            )
        self._make_env = make_env
        self._reward_env = make_env()
        self.spec = check_spaces(self._reward_env)
        self.name = env_name(self._reward_env)
        self.id = ID_PREFIX + self.name
        self._compute_reward = self._reward_env.unwrapped.compute_reward
        self._probe()

    def _probe(self) -> None:
        """One reset and step of a fresh env: the step's reward must be what ``compute_reward``
        gives its goals, for one pair and for a batch, before a run directory exists."""
        adapter = self.make()
        adapter.reset(0, None)
        observation, achieved, desired, reward, *_ = adapter.step(
            np.zeros(self.spec["action_dim"], dtype=np.float32)
        )
        rows = np.stack([achieved, achieved]), np.stack([desired, desired])
        rewards = batched_rewards(self._compute_reward, *rows, self.name)
        if not np.allclose(rewards, reward, rtol=1e-6, atol=1e-6):
            raise ValueError(
                f"{self.name}.compute_reward(achieved_goal, desired_goal, info) gives "
                f"{rewards[0]} for the goals of a step whose reward was {reward}: HER needs them "
                "to agree"
            )
        adapter.env.close()

    def make(self) -> GoalEnvAdapter:
        env = self._make_env()
        spec = check_spaces(env)
        if spec != self.spec:
            raise ValueError(
                f"the env callable made envs of different specs: {spec} and {self.spec}"
            )
        return GoalEnvAdapter(env, spec)

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        return batched_rewards(self._compute_reward, achieved, desired, self.name)
