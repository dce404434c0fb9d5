"""A genuine ``gymnasium.vector.VectorEnv`` over N dynagoal envs, stepped on Rust threads with
the GIL released (``gym.make_vec("dynagoal/<ID>", num_envs=N)``).

Its results equal ``gymnasium.vector.SyncVectorEnv`` over N ``gym.make("dynagoal/<ID>")`` envs
with the same autoreset mode (the tests check it): the same observations, rewards, flags and
infos (dicts of arrays with ``_key`` masks; ``final_obs`` / ``final_info`` under SAME_STEP).
The autoreset rule itself is ``dynagoal_core::VectorEnv``'s.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from dynagoal import _dynagoal
from dynagoal._paths import assets_dir
from dynagoal.envs import (
    as_action,
    goal_rows,
    kwargs_json,
    spaces_for,
    success_key,
    unbatch,
)


def autoreset(mode: AutoresetMode | str) -> AutoresetMode:
    """Gymnasium's enum, from itself, its value (``"NextStep"``) or its name (``"next_step"``)."""
    if isinstance(mode, AutoresetMode):
        return mode
    try:
        return AutoresetMode(mode)
    except ValueError:
        pass
    try:
        return AutoresetMode[str(mode).upper()]
    except KeyError:
        names = ", ".join(m.name.lower() for m in AutoresetMode)
        raise ValueError(f"autoreset mode {mode!r} is not one of {names}") from None


class DynagoalVectorEnv(VectorEnv):
    """``num_envs`` copies of ``env_id``; ``num_threads`` Rust threads step them (default: the
    machine's cores, at most ``num_envs``). ``max_episode_steps`` is the time limit (Gymnasium's
    ``make_vec`` passes the registered one)."""

    def __init__(
        self,
        env_id: str,
        num_envs: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        num_threads: int | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError(
                f"the dynagoal vector env does not render (render_mode={render_mode!r}); "
                "render a single env from gym.make instead"
            )
        mode = autoreset(autoreset_mode)
        self.env_id = env_id
        self.num_envs = int(num_envs)
        self._vector = _dynagoal.VectorEnv(
            env_id, kwargs_json(kwargs), assets_dir(), self.num_envs, mode.name.lower(), num_threads
        )
        self._spec = dict(self._vector.spec())
        self.single_observation_space, self.single_action_space = spaces_for(self._spec)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.render_mode = None
        self.autoreset_mode = mode
        self._success_key = success_key(env_id)

    @property
    def dynagoal_spec(self) -> dict[str, Any]:
        return dict(self._spec)

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        if seed is None:
            seeds = None
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = [None if s is None else int(s) for s in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"{len(seeds)} seeds for {self.num_envs} envs; give one per env or an int"
                )
        if seeds is not None:
            # Gymnasium's generators (and the Rust envs') need non-negative seeds.
            bad = [s for s in seeds if s is not None and s < 0]
            if bad:
                raise ValueError(f"seeds must be non-negative, got {bad}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(
                f"unknown reset options {sorted(options)}; the vector env takes reset_mask"
            )
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(
                    f"reset_mask must be a bool array of shape ({self.num_envs},), "
                    f"got {mask.dtype} {mask.shape}"
                )
            if not mask.any():
                raise ValueError("reset_mask selects no env")
        batch = self._vector.reset(seeds, None if mask is None else [bool(m) for m in mask])
        selected = np.ones(self.num_envs, dtype=bool) if mask is None else mask
        infos: dict[str, Any] = {}
        if self._success_key == "success":
            infos = {"success": batch["is_success"] & selected, "_success": selected.copy()}
        return self._observations(batch), infos

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        actions = as_action(
            actions, (self.num_envs, *self.single_action_space.shape), self.env_id
        )
        batch = self._vector.step(actions)
        return (
            self._observations(batch),
            batch["reward"],
            batch["terminated"],
            batch["truncated"],
            self._infos(batch),
        )

    def busy(self) -> bool:
        """Whether a reset or step of this vector env is running in Rust on another thread."""
        return self._vector.busy()

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        """The envs' reward of goal pairs of shape ``(..., goal_dim)``."""
        achieved, desired, batch = goal_rows(
            achieved_goal, desired_goal, self._spec["goal_dim"], self.env_id
        )
        rewards, _, _ = self._vector.goal_functions(achieved, desired)
        return unbatch(rewards, batch)

    def _infos(self, batch: dict[str, np.ndarray]) -> dict[str, Any]:
        """Gymnasium's vector infos for what each env returned: the step's info for stepped
        envs; a reset's info for envs that NEXT_STEP reset (none for Fetch, ``success`` for
        mazes); under SAME_STEP the ended episodes' ``final_obs`` and ``final_info``."""
        key = self._success_key
        reset = batch["was_reset"]
        has_final = batch["has_final"]
        success = batch["is_success"]
        if key == "is_success":
            present = ~reset & ~has_final  # Fetch's reset info is empty
            values = np.where(present, success, False).astype(np.float32)
        else:
            present = np.ones(self.num_envs, dtype=bool)
            values = success.copy()
        infos: dict[str, Any] = {}
        if present.any():
            infos[key], infos[f"_{key}"] = values, present
        if has_final.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(has_final):
                final_obs[i] = {
                    "observation": batch["final_observation"][i].copy(),
                    "achieved_goal": batch["final_achieved_goal"][i].copy(),
                    "desired_goal": batch["final_desired_goal"][i].copy(),
                }
            final_success = np.where(has_final, batch["final_success"], False)
            if key == "is_success":
                final_success = final_success.astype(np.float32)
            infos["final_obs"], infos["_final_obs"] = final_obs, has_final.copy()
            infos["final_info"] = {key: final_success, f"_{key}": has_final.copy()}
            infos["_final_info"] = has_final.copy()
        return infos

    @staticmethod
    def _observations(batch: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {
            "observation": batch["observation"],
            "achieved_goal": batch["achieved_goal"],
            "desired_goal": batch["desired_goal"],
        }
