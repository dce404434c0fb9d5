"""The Rust vector env through Gymnasium: make_vec, equality with SyncVectorEnv over N single
envs under each autoreset mode, the GIL released while Rust steps, bad input, and the SB3 adapter importable without SB3 (its SB3
tests: test_sb3.py)."""

from __future__ import annotations

import threading

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv

import dynagoal
from dynagoal.vector import DynagoalVectorEnv


def test_make_vec_uses_the_rust_vector_env():
    envs = gym.make_vec("dynagoal/FetchPush-v4", num_envs=3)
    assert isinstance(envs, DynagoalVectorEnv) and isinstance(envs, VectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    single = gym.make("dynagoal/FetchPush-v4")
    assert envs.single_observation_space == single.observation_space
    assert envs.single_action_space == single.action_space
    obs, _ = envs.reset(seed=0)
    assert obs["observation"].shape == (3, 25) and obs in envs.observation_space
    obs, rewards, terminated, truncated, infos = envs.step(envs.action_space.sample())
    assert rewards.shape == (3,) and terminated.dtype == np.bool_ and truncated.dtype == np.bool_
    assert infos["is_success"].dtype == np.float32 and infos["_is_success"].all()


def assert_same(ours, theirs, where):
    if isinstance(theirs, tuple):
        assert isinstance(ours, tuple) and len(ours) == len(theirs), where
        for i, (a, b) in enumerate(zip(ours, theirs)):
            assert_same(a, b, f"{where}[{i}]")
    elif isinstance(theirs, dict):
        assert set(ours) == set(theirs), f"{where}: keys {sorted(ours)} vs {sorted(theirs)}"
        for key in theirs:
            assert_same(ours[key], theirs[key], f"{where}.{key}")
    elif isinstance(theirs, np.ndarray) and theirs.dtype == object:
        assert ours.shape == theirs.shape, where
        for i, (a, b) in enumerate(zip(ours, theirs)):
            if b is None:
                assert a is None, f"{where}[{i}]"
            else:
                assert_same(a, b, f"{where}[{i}]")
    else:
        ours, theirs = np.asarray(ours), np.asarray(theirs)
        assert ours.dtype == theirs.dtype, f"{where}: dtype {ours.dtype} vs {theirs.dtype}"
        np.testing.assert_array_equal(ours, theirs, err_msg=where)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("env_id", ["FetchReach-v4", "PointMaze_UMaze-v3"])
def test_make_vec_equals_n_single_envs(env_id, mode):
    """Gymnasium's SyncVectorEnv over N gym.make envs is the reference for every output; short
    episodes (and a terminating maze) cross several autoresets."""
    n, kwargs = 3, {"max_episode_steps": 4}
    if "Maze" in env_id:
        kwargs["continuing_task"] = False
    ours = gym.make_vec(f"dynagoal/{env_id}", num_envs=n, autoreset_mode=mode, **kwargs)
    theirs = SyncVectorEnv(
        [lambda: gym.make(f"dynagoal/{env_id}", **kwargs) for _ in range(n)], autoreset_mode=mode
    )
    assert_same(ours.reset(seed=5), theirs.reset(seed=5), "reset")
    rng = np.random.default_rng(2)
    for t in range(14):
        actions = rng.uniform(-1, 1, ours.action_space.shape).astype(np.float32)
        assert_same(ours.step(actions), theirs.step(actions), f"step {t}")
    assert_same(
        ours.reset(seed=[1, None, 3]), theirs.reset(seed=[1, None, 3]), "reseed with a list"
    )


def test_disabled_autoreset_takes_a_reset_mask():
    kwargs = {"max_episode_steps": 2}
    ours = gym.make_vec("dynagoal/FetchReach-v4", num_envs=2, autoreset_mode="disabled", **kwargs)
    theirs = SyncVectorEnv(
        [lambda: gym.make("dynagoal/FetchReach-v4", **kwargs) for _ in range(2)],
        autoreset_mode=AutoresetMode.DISABLED,
    )
    assert_same(ours.reset(seed=0), theirs.reset(seed=0), "reset")
    zeros = np.zeros((2, 4), dtype=np.float32)
    for t in range(2):
        assert_same(ours.step(zeros), theirs.step(zeros), f"step {t}")
    with pytest.raises(ValueError, match="autoreset is disabled"):
        ours.step(zeros)
    mask = np.array([True, True])
    assert_same(
        ours.reset(options={"reset_mask": mask}), theirs.reset(options={"reset_mask": mask}), "mask"
    )
    assert_same(ours.step(zeros), theirs.step(zeros), "after the masked reset")


def test_the_gil_is_released_while_rust_steps():
    """Another Python thread runs while a vector step is inside Rust. The env's lock is held only
    inside the step's GIL-free section, so a Python thread that sees it held (``busy()``) ran
    while Rust stepped; with the GIL held across the step no Python thread could look then. No
    timing threshold: the watcher simply runs until the stepping thread is done."""
    envs = DynagoalVectorEnv("AntMaze_Large-v5", num_envs=8, num_threads=1)
    envs.reset(seed=0)
    actions = np.zeros((8, 8), dtype=np.float32)

    def run_steps():
        for _ in range(30):
            envs.step(actions)

    stepper = threading.Thread(target=run_steps)
    seen_busy = 0
    stepper.start()
    while stepper.is_alive():
        seen_busy += envs.busy()
    stepper.join()
    assert seen_busy > 0, "no Python thread ran while Rust stepped"


def test_bad_vector_input_is_a_python_exception():
    envs = gym.make_vec("dynagoal/FetchReach-v4", num_envs=2)
    with pytest.raises(ValueError, match="call reset before step"):
        envs.step(np.zeros((2, 4)))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 4\).*got shape \(4,\)"):
        envs.step(np.zeros(4))
    with pytest.raises(TypeError, match="dtype object"):
        envs.step(np.full((2, 4), None))
    with pytest.raises(ValueError, match="env 1.*not finite"):
        envs.step(np.array([[0, 0, 0, 0], [0, np.inf, 0, 0]]))
    with pytest.raises(ValueError, match="2 seeds for"):
        DynagoalVectorEnv("FetchReach-v4", num_envs=3).reset(seed=[1, 2])
    with pytest.raises(ValueError, match="num_envs must be at least 1"):
        DynagoalVectorEnv("FetchReach-v4", num_envs=0)
    with pytest.raises(ValueError, match="soon"):
        DynagoalVectorEnv("FetchReach-v4", num_envs=1, autoreset_mode="soon")
    with pytest.raises(ValueError, match='did you mean "PointMaze_UMaze-v3"'):
        DynagoalVectorEnv("PointMaze_UMaze-v4", num_envs=1)


def test_the_sb3_module_imports_without_sb3():
    import dynagoal.sb3 as adapter

    if not adapter.HAVE_SB3:
        with pytest.raises(ImportError, match="pip install stable-baselines3"):
            adapter.make_sb3_vec_env("FetchReach-v4")
    assert dynagoal.DynagoalVectorEnv is DynagoalVectorEnv
