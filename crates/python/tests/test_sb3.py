"""The stable-baselines3 tier (`scripts/python_test.sh --sb3`, run by CI after `./dynagoal test`):
SB3's own `check_env` on every registered id (rgb_array included where the machine renders), and
the SB3 `VecEnv` adapter under SAC + `HerReplayBuffer`. It needs torch, so it runs in the torch
venv (scripts/torch_reference_venv.sh); in the plain test venv the whole module skips."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
from stable_baselines3.common.env_checker import check_env as sb3_check_env  # noqa: E402

import dynagoal  # noqa: E402
from dynagoal.sb3 import make_sb3_vec_env  # noqa: E402
from rendering import can_render  # noqa: E402

IDS = dynagoal.registered_ids()

# torch's optimisers load triton, whose libtriton segfaults when it loads after Mesa's EGL driver
# (measured here with gymnasium-robotics' own MuJoCo rendering as well as ours): load it before
# the first render, as a user combining rendering and SB3 in one process has to.
torch = pytest.importorskip("torch")
torch.optim.Adam([torch.zeros(1, requires_grad=True)])


RENDERS = can_render()


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env(env_id):
    renderable = env_id != "PointReach-v0" and RENDERS
    kwargs = {"render_mode": "rgb_array", "width": 64, "height": 64} if renderable else {}
    env = gym.make(f"dynagoal/{env_id}", **kwargs)
    # The unwrapped env, as for Gymnasium's check_env: SB3's checker calls compute_reward on the
    # env it is given, and Gymnasium 1.x wrappers do not forward attributes (the same holds for
    # gymnasium-robotics' envs). warn=True makes it check the batched compute_reward, the call
    # SB3's HerReplayBuffer makes; skip_render_check=False renders in the declared mode.
    sb3_check_env(env.unwrapped, warn=True, skip_render_check=not renderable)
    env.close()


def test_the_adapter_is_an_sb3_vec_env_with_sb3_episode_ends():
    venv = make_sb3_vec_env("dynagoal/FetchReach-v4", num_envs=2)
    assert isinstance(venv, sb3.common.vec_env.VecEnv)
    venv.seed(3)
    first = venv.reset()
    single = gym.make("dynagoal/FetchReach-v4")
    expected, _ = single.reset(seed=3)
    np.testing.assert_array_equal(first["observation"][0], expected["observation"])
    for step in range(50):
        observations, rewards, dones, infos = venv.step(np.zeros((2, 4), dtype=np.float32))
        assert rewards.shape == (2,) and dones.shape == (2,)
        assert dones.all() == (step == 49), "FetchReach's time limit is 50 steps"
    assert all(info["TimeLimit.truncated"] and "terminal_observation" in info for info in infos)
    # Auto-reset in the same step: the returned observation is the next episode's first.
    assert not np.array_equal(observations["observation"], np.stack([i["terminal_observation"]["observation"] for i in infos]))


def test_sac_with_her_relabels_through_the_adapters_compute_reward():
    venv = make_sb3_vec_env("dynagoal/FetchReach-v4", num_envs=2)
    model = sb3.SAC(
        "MultiInputPolicy",
        venv,
        replay_buffer_class=sb3.HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
        learning_starts=100,
        buffer_size=1000,
        seed=0,
        device="cpu",
    )
    model.learn(300)
    buffer = model.replay_buffer
    assert buffer.size() * venv.num_envs >= 300
    samples = buffer.sample(512)
    # Most sampled goals are relabelled (4 of 5); their rewards came from the env's batched
    # compute_reward through the adapter's env_method, so they must equal it here.
    expected = gym.make("dynagoal/FetchReach-v4").unwrapped.compute_reward(
        samples.next_observations["achieved_goal"].numpy(),
        samples.observations["desired_goal"].numpy(),
        {},
    )
    np.testing.assert_array_equal(samples.rewards.numpy().ravel(), expected.astype(np.float32))
    assert set(np.unique(expected)) <= {-1.0, 0.0} and (expected == 0.0).any()
