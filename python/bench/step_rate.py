"""Env steps per second from Python, coadapt's envs side by side with Gymnasium's own
``HalfCheetah-v5`` (MuJoCo's Python bindings), all measured in this one run.

    .venv/bin/python python/bench/step_rate.py [--seconds 3] [--envs 64]

Prints the machine's load, each rate, and the ratios the README quotes. Physics per step is not
the same: Gymnasium's HalfCheetah-v5 steps 5 substeps of 0.01 s (0.05 s simulated), coadapt's
bodies 4 substeps of 0.004125 s (0.0165 s), the reference's timing; the substeps per second of
simulated time are printed too, so the rates can be read per unit of physics as well.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import gymnasium
import numpy as np

import coadapt

ACTIONS = 1024  # pre-drawn actions, cycled, so that sampling costs nothing on either side


def rate(step, seconds: float, per_call: int = 1) -> float:
    """Calls of ``step(i)`` per second × ``per_call``, over at least ``seconds`` (after a warm-up)."""
    for i in range(50):
        step(i)
    calls, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        for _ in range(100):
            step(calls)
            calls += 1
    return calls * per_call / elapsed


def single(env_id: str, seconds: float, **kwargs) -> float:
    env = gymnasium.make(env_id, **kwargs)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (ACTIONS, *env.action_space.shape)).astype(np.float32)

    def step(i: int) -> None:
        _, _, terminated, truncated, _ = env.step(actions[i % ACTIONS])
        if terminated or truncated:
            env.reset()

    return rate(step, seconds)


def vector(envs: gymnasium.vector.VectorEnv, seconds: float) -> float:
    envs.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (ACTIONS, *envs.action_space.shape)).astype(np.float32)
    return rate(lambda i: envs.step(actions[i % ACTIONS]), seconds, envs.num_envs)


def rust_only(num_envs: int, seconds: float) -> float:
    """The batch stepped entirely in Rust (random actions drawn there): the extension's own rate."""
    core = coadapt.core.BatchEnv("half-cheetah", np.ones((num_envs, 6), np.float32))
    core.reset(list(range(num_envs)), np.zeros((num_envs, core.obs_dim), np.float32))
    return rate(lambda i: core.step_random(10, i), seconds, 10 * num_envs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="measuring time per figure")
    parser.add_argument("--envs", type=int, default=64, help="bodies in the vector envs")
    args = parser.parse_args()
    warnings.filterwarnings("ignore", message=".*settotalmass.*")
    n, s = args.envs, args.seconds
    print(f"load before: {os.getloadavg()}; cores: {os.cpu_count()}")
    designs = np.random.default_rng(0).uniform(0.8, 2.0, (n, 6)).astype(np.float32)
    figures = {
        "gymnasium HalfCheetah-v5, one env": single("HalfCheetah-v5", s),
        "coadapt HalfCheetah-v0, one env": single("coadapt/HalfCheetah-v0", s, design=[1.2] * 6),
        f"gymnasium SyncVectorEnv of {n} HalfCheetah-v5": vector(gymnasium.make_vec("HalfCheetah-v5", num_envs=n, vectorization_mode="sync"), s),
        f"coadapt DesignBatchEnv, {n} designs": vector(coadapt.DesignBatchEnv("half-cheetah", designs), s),
        "coadapt Rust only, one env (one core)": rust_only(1, s),
        f"coadapt Rust only, {n} envs": rust_only(n, s),
    }
    print(f"load after: {os.getloadavg()}")
    for name, value in figures.items():
        print(f"{name:48s} {value:10.0f} steps/s")
    v = list(figures.values())
    cores = os.cpu_count() or 1
    print(f"single env, coadapt / gymnasium:                 {v[1] / v[0]:.2f}x")
    print(f"vector env, coadapt batch / SyncVectorEnv:       {v[3] / v[2]:.2f}x")
    print(f"batch per core / Rust one env on one core:       {v[3] / cores / v[4]:.2f} ({cores} cores)")
    print(f"batch from Python / the same batch in Rust only: {v[3] / v[5]:.2f}")
    print("simulated substeps per simulated second: gymnasium 100 (5 x 0.01 s per step), coadapt 242 (4 x 0.004125 s)")


if __name__ == "__main__":
    main()
