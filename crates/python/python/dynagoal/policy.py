"""A saved policy in stable-baselines3's shape conventions: ``dynagoal.load_policy(path)``.

    policy = dynagoal.load_policy("runs/reach")       # a run directory, or a .safetensors file
    action, _ = policy.predict(observation)           # one goal-dict observation -> (action_dim,)
    actions, _ = policy.predict(batch)                # rows of them -> (n, action_dim)
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Union

import numpy as np

from dynagoal import _dynagoal

PathLike = Union[str, "os.PathLike[str]"]


class Policy:
    """A policy ``dynagoal train`` saved: its actor and observation normalisers, acting on
    Gymnasium-Robotics' goal-dict observations."""

    def __init__(self, path: PathLike, seed: int = 0) -> None:
        self._policy = _dynagoal.Policy(os.fspath(path), int(seed))

    @property
    def env_id(self) -> str:
        """The env the policy was trained on."""
        return str(self._policy.env_id)

    @property
    def path(self) -> str:
        return str(self._policy.path)

    @property
    def reads_achieved_goal(self) -> bool:
        """Whether the actor sees the achieved goal too (``agent.policy_input =
        "observation_achieved_desired_goal"``, the AntMaze recipes': Gymnasium's AntMaze
        observation lacks the Ant's x and y)."""
        return str(self._policy.policy_input) == "observation_achieved_desired_goal"

    def __repr__(self) -> str:
        return f"Policy({self.env_id!r}, {self.path!r})"

    def predict(
        self,
        observation: Mapping[str, Any],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """``(actions, None)`` as stable-baselines3's ``predict`` returns them: float32 actions
        of shape ``(action_dim,)`` for one observation, ``(n, action_dim)`` for a batch.
        ``observation`` is a goal dict (``observation``, ``desired_goal``, and ``achieved_goal``
        where :attr:`reads_achieved_goal`; otherwise it is not read). Deterministic by default, as ``dynagoal eval`` evaluates; with
        ``deterministic=False`` a SAC or TQC actor samples its squashed Gaussian (a DDPG actor
        acts deterministically, as stable-baselines3's does). ``state`` and ``episode_start``
        are stable-baselines3's recurrent-policy arguments, unused."""
        if not isinstance(observation, Mapping) or not {"observation", "desired_goal"} <= set(
            observation
        ):
            raise TypeError(
                "predict takes a goal-dict observation with 'observation' and 'desired_goal' "
                f"(Gymnasium-Robotics' GoalEnv), got {type(observation).__name__}"
            )
        dims = {
            "observation": self._policy.observation_dim,
            "desired_goal": self._policy.goal_dim,
        }
        if self.reads_achieved_goal:
            if "achieved_goal" not in observation:
                raise TypeError(
                    f"the {self.env_id} policy reads 'achieved_goal' too (it was trained with "
                    "agent.policy_input = 'observation_achieved_desired_goal'); pass the env's "
                    "whole goal dict"
                )
            dims["achieved_goal"] = self._policy.goal_dim
        arrays = {}
        for key, dim in dims.items():
            array = np.asarray(observation[key])
            if array.dtype.kind not in "fiu":
                raise TypeError(f"observation[{key!r}] has dtype {array.dtype}, not numbers")
            if array.ndim not in (1, 2) or array.shape[-1] != dim:
                raise ValueError(
                    f"observation[{key!r}] has shape {array.shape}; the {self.env_id} policy "
                    f"takes ({dim},) or (n, {dim})"
                )
            arrays[key] = array
        single = arrays["observation"].ndim == 1
        for key in arrays:
            if (arrays[key].ndim == 1) != single or (
                not single and len(arrays["observation"]) != len(arrays[key])
            ):
                raise ValueError(
                    f"observation shapes {arrays['observation'].shape} and "
                    f"{arrays[key].shape} ({key!r}) are not the same batch"
                )
        rows = {key: np.ascontiguousarray(np.atleast_2d(a), dtype=np.float64) for key, a in arrays.items()}
        actions = self._policy.act(
            rows["observation"], rows.get("achieved_goal"), rows["desired_goal"], bool(deterministic)
        )
        return (actions[0] if single else actions), None


def load_policy(path: PathLike, seed: int = 0) -> Policy:
    """The policy of a run directory (its ``policy.safetensors``, checked against the run's env)
    or of a policy file; ``seed`` starts the stream of stochastic actions."""
    return Policy(path, seed=seed)
