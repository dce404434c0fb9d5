"""A stable-baselines3 ``VecEnv`` over the Rust vector env, so SB3 (SAC/TQC + ``HerReplayBuffer``)
uses it without glue. Importable without SB3; ``make_sb3_vec_env`` needs it installed.

SB3's conventions: auto-reset in the same step, the episode's last observation in
``infos[i]["terminal_observation"]``, ``TimeLimit.truncated`` in the infos, ``is_success`` for
its success logging, and ``env_method("compute_reward", achieved, desired, infos)`` batched.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from dynagoal.vector import DynagoalVectorEnv

try:
    from stable_baselines3.common.vec_env import VecEnv as _VecEnvBase

    HAVE_SB3 = True
except ImportError:  # SB3 is optional: the class exists, making one says what is missing
    _VecEnvBase = object
    HAVE_SB3 = False


class DynagoalSb3VecEnv(_VecEnvBase):  # type: ignore[misc, valid-type]
    """``num_envs`` copies of ``env_id`` (without the ``dynagoal/`` prefix), stepped in Rust."""

    def __init__(self, env_id: str, num_envs: int = 1, **kwargs: Any) -> None:
        if not HAVE_SB3:
            raise ImportError(
                "DynagoalSb3VecEnv needs stable-baselines3: pip install stable-baselines3"
            )
        env_id = env_id.removeprefix("dynagoal/")
        self._vector = DynagoalVectorEnv(env_id, num_envs, autoreset_mode="same_step", **kwargs)
        self._success_key = self._vector._success_key
        self._seeds: list[int | None] = [None] * num_envs
        self._actions: np.ndarray | None = None
        super().__init__(
            num_envs,
            self._vector.single_observation_space,
            self._vector.single_action_space,
        )
        self.render_mode = None

    def reset(self) -> dict[str, np.ndarray]:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        observations, _ = self._vector.reset(seed=seeds)
        self._seeds = [None] * self.num_envs
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, list[dict]]:
        assert self._actions is not None, "step_async first"
        observations, rewards, terminated, truncated, infos = self._vector.step(self._actions)
        key = self._success_key
        final = infos.get("_final_obs", np.zeros(self.num_envs, dtype=bool))
        env_infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            info: dict[str, Any] = {"TimeLimit.truncated": bool(truncated[i] and not terminated[i])}
            if final[i]:
                info["terminal_observation"] = infos["final_obs"][i]
                info["is_success"] = float(infos["final_info"][key][i])
            elif f"_{key}" in infos and infos[f"_{key}"][i]:
                info["is_success"] = float(infos[key][i])
            env_infos.append(info)
        dones = terminated | truncated
        return observations, rewards.astype(np.float32), dones, env_infos

    def close(self) -> None:
        pass

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        self._seeds = [None if seed is None else seed + i for i in range(self.num_envs)]
        return self._seeds

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self._vector, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError(f"the dynagoal vector env has no settable attribute {attr_name!r}")

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        method = getattr(self._vector, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)


def make_sb3_vec_env(env_id: str, num_envs: int = 1, **kwargs: Any) -> DynagoalSb3VecEnv:
    """The Rust vector env as a stable-baselines3 ``VecEnv``."""
    return DynagoalSb3VecEnv(env_id, num_envs, **kwargs)
