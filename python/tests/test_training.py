"""A user's own co-design loop in pure NumPy, on the envs as Gymnasium hands them out:
augmented random search of a linear policy on one body, then a random search over designs
with the batch env."""

from __future__ import annotations

import gymnasium
import numpy as np

import coadapt


def episode_return(env: gymnasium.Env, weights: np.ndarray, seed: int, steps: int) -> float:
    obs, _ = env.reset(seed=seed)
    total = 0.0
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(np.tanh(weights @ obs))
        total += reward
        if terminated or truncated:
            break
    return total


def test_random_search_of_a_linear_policy_improves_it():
    """ARS (Mania et al. 2018, V1) for 4 iterations × 4 directions × 2 signs × 150 steps
    = 4800 env steps; the policy ends better than it started."""
    env = gymnasium.make("coadapt/HalfCheetah-v0", design=[1.2] * 6)
    rng = np.random.default_rng(0)
    weights = np.zeros((6, 17))
    start = episode_return(env, weights, seed=0, steps=150)
    steps = 0
    for _ in range(4):
        deltas = rng.normal(size=(4, 6, 17))
        plus = np.array([episode_return(env, weights + 0.1 * d, 0, 150) for d in deltas])
        minus = np.array([episode_return(env, weights - 0.1 * d, 0, 150) for d in deltas])
        steps += 2 * 4 * 150
        spread = np.concatenate([plus, minus]).std() + 1e-8
        weights += 0.05 / (4 * spread) * np.einsum("k,kij->ij", plus - minus, deltas)
    assert steps == 4800
    assert episode_return(env, weights, seed=0, steps=150) > start


GAIT_PHASE = np.array([0.0, 0.5, 1.0, np.pi, np.pi + 0.5, np.pi + 1.0])


def gait(t: int) -> np.ndarray:
    """An open-loop gait: every joint a sine, phase-shifted."""
    return np.sin(0.35 * t + GAIT_PHASE).astype(np.float32)


def batch_returns(designs: np.ndarray, steps: int) -> np.ndarray:
    """Each body's return under the gait for ``steps`` steps, all reset with seed 0."""
    envs = coadapt.DesignBatchEnv("half-cheetah", num_envs=len(designs))
    obs, _ = envs.reset(seed=0, options={"designs": designs})
    returns = np.zeros(len(designs))
    for t in range(steps):
        obs, rewards, terminated, truncated, _ = envs.step(np.tile(gait(t), (len(designs), 1)))
        assert np.isfinite(obs).all()
        returns += rewards
    return returns


def test_random_design_search_with_the_batch_env():
    """16 random designs evaluated at once with an open-loop gait for 200 steps (3200 body
    steps): each body moves as a lone body of its design does, and the designs change the
    returns. (Bug: it asserted only that returns differ, which the bodies' different start
    states give without any design.)"""
    space = coadapt.design_space("half-cheetah")
    designs = np.random.default_rng(1).uniform(space.low, space.high, size=(16, 6)).astype(np.float32)
    returns = batch_returns(designs, 200)
    default = batch_returns(np.ones_like(designs), 200)
    assert np.abs(returns - default).min() > 1e-3, "every body's design changes its return"
    best = int(np.argmax(returns))
    lone = coadapt.CoadaptEnv("half-cheetah", design=designs[best])
    lone.reset(seed=best)  # body i of a batch reset with seed s starts from seed s + i
    alone = sum(lone.step(gait(t))[1] for t in range(200))
    assert np.isclose(alone, returns[best], rtol=1e-5), (alone, returns[best])
