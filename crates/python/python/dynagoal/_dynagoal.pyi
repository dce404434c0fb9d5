"""Type stubs of the Rust extension (crates/python/src/lib.rs)."""

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]

def registered_ids() -> list[str]: ...
def registered_max_episode_steps(id: str) -> int: ...

class Env:
    def __init__(self, id: str, kwargs_json: str, assets_dir: str, renderable: bool) -> None: ...
    def spec(self) -> dict[str, Any]: ...
    def reset(
        self,
        seed: int | None = None,
        goal: list[float] | None = None,
        initial_xy: tuple[float, float] | None = None,
    ) -> tuple[F64, F64, F64, bool]: ...
    def step(
        self, action: npt.NDArray[np.float32]
    ) -> tuple[F64, F64, F64, float, bool, bool, bool]: ...
    def set_goal(self, goal: list[float]) -> tuple[F64, F64, F64]: ...
    def render(self, width: int, height: int) -> npt.NDArray[np.uint8]: ...
    def goal_functions(
        self, achieved: F64, desired: F64
    ) -> tuple[F64, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]: ...

class VectorEnv:
    def __init__(
        self,
        id: str,
        kwargs_json: str,
        assets_dir: str,
        num_envs: int,
        autoreset_mode: str,
        num_threads: int | None = None,
    ) -> None: ...
    def spec(self) -> dict[str, Any]: ...
    def reset(
        self, seeds: list[int | None] | None = None, mask: list[bool] | None = None
    ) -> dict[str, npt.NDArray[Any]]: ...
    def step(self, actions: npt.NDArray[np.float32]) -> dict[str, npt.NDArray[Any]]: ...
    def busy(self) -> bool: ...
    def goal_functions(
        self, achieved: F64, desired: F64
    ) -> tuple[F64, npt.NDArray[np.bool_], npt.NDArray[np.bool_]]: ...

def train(request: dict[str, Any], reporter: Any) -> dict[str, Any]: ...
def evaluation_reset_seeds(seed: int, episodes: int) -> list[int]: ...

class Policy:
    env_id: str
    path: Path
    verified: bool
    observation_dim: int
    goal_dim: int
    action_dim: int
    policy_input: str
    def __init__(self, path: str, seed: int = 0) -> None: ...
    def act(
        self,
        observations: F64,
        achieved_goals: F64 | None,
        desired_goals: F64,
        deterministic: bool,
    ) -> npt.NDArray[np.float32]: ...
