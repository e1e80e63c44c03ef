"""Env steps per second from Python, coadapt's envs side by side with Gymnasium's own
``HalfCheetah-v5`` (MuJoCo's Python bindings), all measured in this one run.

    .venv/bin/python python/bench/step_rate.py [--seconds 0.2] [--rounds 30] [--envs 64]

Every figure is measured once per round, the rounds one after another, and each ratio is taken
within a round: this machine's rates drift by up to 2x between seconds, which a ratio of two
figures taken a second apart mostly cancels. The ratios printed are the medians over the rounds,
with their range.

Each ratio compares equal bodies: the one-env figures all use the unscaled design (xi = 1, the
body Gymnasium's cheetah has), the batch figures all use the same N random designs. A body's
physics cost depends on its design (its contacts with the ground: 1.1-1.4x between xi = 1 and
xi = 2 here), so mixing designs would misread the binding's overhead.

The ceilings are what a binding of zero cost would reach: the env stepped in Rust alone
(actions drawn there) against Gymnasium. Physics per step is not the same: Gymnasium's
HalfCheetah-v5 steps 5 substeps of 0.01 s (0.05 s simulated), coadapt's bodies 4 substeps of
0.004125 s (0.0165 s), the reference's timing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import warnings
from typing import Callable

import gymnasium
import numpy as np

import coadapt

ACTIONS = 1024  # pre-drawn actions, cycled, so that sampling costs nothing on either side
RUST_STEPS = 10  # steps per call when stepping in Rust only
WARM_UP = 0.05  # seconds each figure steps before it is timed, in every round

#: A way to advance an env: ``step(i)`` makes ``per_call`` env steps.
Stepper = tuple[Callable[[int], object], int]


def rate(stepper: Stepper, seconds: float) -> float:
    """Env steps per second of ``stepper``, over at least ``seconds``, after ``WARM_UP``
    seconds of stepping: the same time for every figure (a batch's worker threads, asleep
    while the other figures ran, are awake again by then)."""
    step, per_call = stepper
    warm_up, i = time.perf_counter() + WARM_UP, 0
    while time.perf_counter() < warm_up:
        step(i)
        i += 1
    calls, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        for _ in range(20):
            step(calls)
            calls += 1
    return calls * per_call / elapsed


def single(env_id: str, **kwargs) -> Stepper:
    """One env of ``gymnasium.make(env_id)``, reset at the end of each episode."""
    env = gymnasium.make(env_id, **kwargs)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (ACTIONS, *env.action_space.shape)).astype(np.float32)

    def step(i: int) -> None:
        _, _, terminated, truncated, _ = env.step(actions[i % ACTIONS])
        if terminated or truncated:
            env.reset()

    return step, 1


def vector(envs: gymnasium.vector.VectorEnv) -> Stepper:
    """A vector env (autoreset is its own)."""
    envs.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (ACTIONS, *envs.action_space.shape)).astype(np.float32)
    return (lambda i: envs.step(actions[i % ACTIONS])), envs.num_envs


def rust_batch(designs: np.ndarray) -> Stepper:
    """The batch of ``designs`` stepped entirely in Rust, on every core (random actions drawn
    there): the extension's own rate."""
    core = coadapt.core.BatchEnv("half-cheetah", designs)
    core.reset(list(range(len(designs))), np.zeros((len(designs), core.obs_dim), np.float32))
    return (lambda i: core.step_random(RUST_STEPS, i)), RUST_STEPS * len(designs)


def rust_one_core(designs: np.ndarray) -> Stepper:
    """Each of ``designs`` as a batch of one, stepped in Rust in turn: one core's rate on the
    same bodies."""
    ones = [rust_batch(xi[None, :]) for xi in designs]
    return (lambda i: [step(i) for step, _ in ones]), RUST_STEPS * len(designs)


def measure(steppers: dict[str, Stepper], seconds: float, rounds: int) -> dict[str, list[float]]:
    """Each stepper's rate, once per round."""
    rates: dict[str, list[float]] = {name: [] for name in steppers}
    for _ in range(rounds):
        for name, stepper in steppers.items():
            rates[name].append(rate(stepper, seconds))
    return rates


def ratio_line(label: str, num: list[float], den: list[float]) -> str:
    per_round = [a / b for a, b in zip(num, den)]
    return f"{label:60s} {statistics.median(per_round):5.2f}  ({min(per_round):.2f}-{max(per_round):.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=0.2, help="measuring time per figure and round")
    parser.add_argument("--rounds", type=int, default=30, help="rounds; ratios are medians over them")
    parser.add_argument("--envs", type=int, default=64, help="bodies in the vector envs")
    args = parser.parse_args()
    warnings.filterwarnings("ignore", message=".*settotalmass.*")
    n = args.envs
    print(f"load before: {os.getloadavg()}; cores: {os.cpu_count()}")
    unscaled = np.ones((1, 6), np.float32)
    designs = np.random.default_rng(0).uniform(0.8, 2.0, (n, 6)).astype(np.float32)
    steppers = {
        "gym": single("HalfCheetah-v5"),
        "one": single("coadapt/HalfCheetah-v0"),
        "one rust": rust_batch(unscaled),
        "gym vec": vector(gymnasium.make_vec("HalfCheetah-v5", num_envs=n, vectorization_mode="sync")),
        "batch": vector(coadapt.DesignBatchEnv("half-cheetah", designs)),
        "batch rust": rust_batch(designs),
        "batch rust one core": rust_one_core(designs),
    }
    names = {
        "gym": "gymnasium HalfCheetah-v5, one env",
        "one": "coadapt HalfCheetah-v0 (xi = 1), one env",
        "one rust": "coadapt Rust only, one env (xi = 1)",
        "gym vec": f"gymnasium SyncVectorEnv of {n} HalfCheetah-v5",
        "batch": f"coadapt DesignBatchEnv, {n} random designs",
        "batch rust": f"coadapt Rust only, the same {n} designs, all cores",
        "batch rust one core": f"coadapt Rust only, the same {n} designs, one core",
    }
    r = measure(steppers, args.seconds, args.rounds)
    print(f"load after: {os.getloadavg()}; {args.rounds} rounds of {args.seconds} s per figure")
    for key, name in names.items():
        print(f"{name:60s} {statistics.median(r[key]):8.0f} steps/s  ({min(r[key]):.0f}-{max(r[key]):.0f})")
    cores = os.cpu_count() or 1
    per_core = [b / cores for b in r["batch"]]
    print("ratios, median over rounds (range):")
    print(ratio_line("single env, coadapt / gymnasium", r["one"], r["gym"]))
    print(ratio_line("  ceiling: coadapt in Rust only / gymnasium", r["one rust"], r["gym"]))
    print(ratio_line("  coadapt from Python / in Rust only", r["one"], r["one rust"]))
    print(ratio_line("vector env, DesignBatchEnv / SyncVectorEnv", r["batch"], r["gym vec"]))
    print(ratio_line("  ceiling: the batch in Rust only / SyncVectorEnv", r["batch rust"], r["gym vec"]))
    print(ratio_line("  DesignBatchEnv from Python / the same batch in Rust only", r["batch"], r["batch rust"]))
    print(ratio_line(f"  DesignBatchEnv per core / Rust on one core ({cores} cores)", per_core, r["batch rust one core"]))
    rust_per_core = [b / cores for b in r["batch rust"]]
    print(ratio_line("  ceiling: the batch in Rust only per core / on one core", rust_per_core, r["batch rust one core"]))
    print("simulated substeps per simulated second: gymnasium 100 (5 x 0.01 s per step), coadapt 242 (4 x 0.004125 s)")


if __name__ == "__main__":
    main()
