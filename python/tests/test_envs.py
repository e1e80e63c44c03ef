"""The Gymnasium envs: Gymnasium's own checker, the design space, errors, rendering, and the
same trajectory as the Rust library's."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import coadapt
from conftest import env_ids


# The robot part of an observation is unbounded, as in Gymnasium's own MuJoCo envs, which
# get the same two notes from `check_env`.
UNBOUNDED = ("A Box observation space minimum value is -infinity", "A Box observation space maximum value is infinity")


def checked(env: gymnasium.Env) -> list[str]:
    """Runs `check_env` on the unwrapped env (as it recommends); returns its warnings but
    the notes on unbounded observations."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    messages = [str(w.message) for w in caught]
    return [m for m in messages if not any(note in m for note in UNBOUNDED)]


@pytest.mark.parametrize("env_id", env_ids())
def test_check_env_passes_with_and_without_a_design_change(env_id):
    env = gymnasium.make(env_id, render_mode="rgb_array")
    assert checked(env) == []
    changed = gymnasium.make(env_id, design_in_obs=True)
    space = changed.unwrapped.design_space
    changed.unwrapped.set_design(space.low + 0.25 * (space.high - space.low))
    assert checked(changed) == []


def test_spaces_design_and_info():
    env = gymnasium.make("coadapt/HalfCheetah-v0", design=[1.2] * 6)
    space = env.unwrapped.design_space
    assert isinstance(space, gymnasium.spaces.Box) and space.dtype == np.float32
    np.testing.assert_array_equal(space.low, np.float32([0.8] * 6))
    np.testing.assert_array_equal(space.high, np.float32([2.0] * 6))
    assert env.observation_space.shape == (17,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (6,) and env.action_space.dtype == np.float32
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (17,)
    np.testing.assert_array_equal(info["design"], np.float32([1.2] * 6))
    *_, info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(info["design"], np.float32([1.2] * 6))

    with_xi = gymnasium.make("coadapt/Walker2d-v0", design_in_obs=True)
    obs, _ = with_xi.reset(seed=0, options={"design": [0.6, 1.4, 1.0, 1.0, 0.9, 1.1]})
    assert obs.shape == (23,)
    np.testing.assert_array_equal(obs[17:], np.float32([0.6, 1.4, 1.0, 1.0, 0.9, 1.1]))
    assert with_xi.observation_space.contains(obs)


def test_a_design_change_changes_the_body_and_needs_a_reset():
    env = gymnasium.make("coadapt/HalfCheetah-v0").unwrapped
    before, _ = env.reset(seed=1)
    env.set_design([2.0] * 6)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(6, np.float32))
    after, info = env.reset(seed=1)
    assert not np.array_equal(before, after), "longer legs stand differently"
    np.testing.assert_array_equal(info["design"], np.float32([2.0] * 6))


def test_bad_designs_raise_value_error_with_the_cli_message(cli, tmp_path):
    for design in ([3.0, 1, 1, 1, 1, 1], [1.0] * 5, [1, 1, float("nan"), 1, 1, 1]):
        text = ",".join(str(x) for x in design)
        shown = cli("env", "show", "--env", "half-cheetah", "--design", text, "--out", str(tmp_path / "x.svg"))
        with pytest.raises(ValueError) as made:
            gymnasium.make("coadapt/HalfCheetah-v0", design=design)
        message = str(made.value)
        assert shown.returncode == 2
        assert shown.stderr.strip() == f"error: invalid --design: {message}"
        env = gymnasium.make("coadapt/HalfCheetah-v0").unwrapped
        with pytest.raises(ValueError) as changed:
            env.set_design(design)
        assert str(changed.value) == message
        np.testing.assert_array_equal(env.design, np.ones(6, np.float32)), "a rejected design changes nothing"


def test_bad_actions_raise_value_error_and_no_nan_leaves_step():
    env = gymnasium.make("coadapt/Walker2d-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"^action value 2 is NaN; actions must be finite \(values outside \[-1, 1\] are clipped\)$"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0], np.float32))
    with pytest.raises(ValueError, match=r"^action has 5 values, expected 6$"):
        env.step(np.zeros(5, np.float32))
    rng = np.random.default_rng(0)
    for design in (env.design_space.low, env.design_space.high):
        env.set_design(design)
        env.reset(seed=0)
        for _ in range(300):
            # Far outside [-1, 1]: clipped, so the body moves at full torque.
            obs, reward, terminated, truncated, _ = env.step(rng.choice([-1e6, 1e6], 6).astype(np.float32))
            assert np.isfinite(obs).all() and np.isfinite(reward)
            if terminated or truncated:
                env.reset()


def test_render_rgb_array_draws_the_body():
    env = gymnasium.make("coadapt/HalfCheetah-v0", render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (320, 640, 3) and image.dtype == np.uint8
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 3, "background, ground and body"
    plain = gymnasium.make("coadapt/HalfCheetah-v0")
    plain.reset(seed=0)
    assert plain.render() is None


@pytest.mark.parametrize("name", ["half-cheetah", "walker2d"])
def test_same_seed_same_trajectory_from_python_and_from_rust(name):
    """The Rust library's rollout (its random policy) replayed through `gymnasium.make`:
    every observation and reward is bit-identical."""
    design = [1.1, 0.9, 1.2, 1.0, 0.95, 1.05]
    obs, actions, rewards = coadapt.random_rollout(name, design, seed=7, steps=400, policy_seed=3)
    env_id = {"half-cheetah": "coadapt/HalfCheetah-v0", "walker2d": "coadapt/Walker2d-v0"}[name]
    env = gymnasium.make(env_id, design=design, design_in_obs=True)
    first, _ = env.reset(seed=7)
    np.testing.assert_array_equal(first, obs[0])
    for t, action in enumerate(actions):
        step_obs, reward, *_ = env.step(action)
        assert np.float32(reward) == rewards[t]
        if t + 1 < len(obs):
            np.testing.assert_array_equal(step_obs, obs[t + 1])
    assert len(actions) >= 5
