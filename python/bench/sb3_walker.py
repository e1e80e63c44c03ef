"""Stable-Baselines3's SAC against coadapt's own SAC on the walker's default design.

An outside check of the walker (issue 30): does an independent SAC learn on
``coadapt/Walker2d-v0`` as coadapt's does? Both sides use the same schedule: an episode of the
current policy, then its gradient updates on batches of 256; the first 3 episodes collect
without updates. After each episode, one deterministic evaluation episode (coadapt's
``charts/eval_return``). The same environment steps and updates therefore stand behind each
point on both sides. Two budgets (``--budget``):

- ``episodes``: 60 episodes, 240 updates after each (the comparison protocol's rate;
  ``configs/walker-sac.toml``);
- ``steps``: episodes until they took 20 000 env steps, one update per step collected
  (``configs/walker-sac-steps.toml``; SB3's ``gradient_steps = -1``).

SB3 at coadapt's SAC settings: three hidden layers of 200 for the policy and both critics,
α = 0.01 fixed, γ = 0.99, τ = 0.005, Adam at 3e-4, the first episodes acting with the untrained
policy. What still differs, and cannot be set in SB3: coadapt clips each gradient element to
±1, initialises hidden biases at 0.1 and last layers small, and draws 26 of each batch's 256
from its population buffer (the same data here: one design).

Needs ``stable-baselines3`` (and torch) beside the ``coadapt`` package, which ``scripts/setup.sh``
does not install: ``pip install stable-baselines3 target/wheels/coadapt-*.whl``. Then

    python python/bench/sb3_walker.py --seeds 0 1 2 --coadapt target/release/coadapt --out docs/results/walker-sb3.csv
    python python/bench/sb3_walker.py --budget steps --seeds 0 1 2 --out docs/results/walker-sb3-steps.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import tempfile
import warnings
from pathlib import Path

import gymnasium
import numpy as np

import coadapt  # noqa: F401  (registers coadapt/Walker2d-v0)

EPISODES = 60
UPDATES = 240
STEPS = 20_000
WARMUP_EPISODES = 3
BATCH = 256
CONFIGS = {"episodes": "configs/walker-sac.toml", "steps": "configs/walker-sac-steps.toml"}


def finished(budget: str, episodes: int, env_steps: int) -> bool:
    """Whether a run of ``budget`` is over after ``episodes`` episodes of ``env_steps`` steps."""
    if budget == "episodes":
        return episodes >= EPISODES
    return episodes >= WARMUP_EPISODES and env_steps >= STEPS


def updates_after(budget: str, episode: int, steps: int) -> int:
    """The updates after episode ``episode`` (from 0) of ``steps`` env steps."""
    if episode < WARMUP_EPISODES:
        return 0
    return UPDATES if budget == "episodes" else steps


def evaluate(model, env: gymnasium.Env, seed: int) -> float:
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        done = terminated or truncated
    return total


def sb3_curve(seed: int, budget: str, threads: int) -> list[dict]:
    """One SB3 run: a row per episode (env steps and updates so far, evaluation return)."""
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(threads)
    env = gymnasium.make("coadapt/Walker2d-v0")
    eval_env = gymnasium.make("coadapt/Walker2d-v0")
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=3e-4,
        buffer_size=1_000_000,
        # 0: the first episodes act with the untrained policy, as coadapt's do.
        learning_starts=0,
        batch_size=BATCH,
        tau=0.005,
        gamma=0.99,
        train_freq=(1, "episode"),
        gradient_steps=0,
        ent_coef=0.01,
        policy_kwargs={"net_arch": [200, 200, 200]},
        seed=seed,
        verbose=0,
    )
    rows, updates, episode = [], 0, 0
    while not finished(budget, episode, model.num_timesteps):
        # learn() collects one whole episode (train_freq), then takes gradient_steps updates:
        # -1 is as many as the episode's steps.
        per_step = budget == "steps" and episode >= WARMUP_EPISODES
        model.gradient_steps = -1 if per_step else updates_after(budget, episode, 0)
        before = model.num_timesteps
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the loss means of 0 updates
            model.learn(total_timesteps=1, reset_num_timesteps=episode == 0, log_interval=None)
        updates += updates_after(budget, episode, model.num_timesteps - before)
        rows.append({"seed": seed, "learner": "sb3", "episode": episode, "env_steps": model.num_timesteps, "updates": updates, "eval_return": evaluate(model, eval_env, 10_000 + episode)})
        episode += 1
    return rows


def coadapt_curve(binary: str, seed: int, root: Path, budget: str) -> list[dict]:
    """One coadapt run of the budget's config: a row per episode from its metrics.jsonl."""
    out = root / f"coadapt-seed-{seed}"
    subprocess.run([binary, "run", "--config", CONFIGS[budget], "--seed", str(seed), "--out", str(out), "--quiet", "--no-report"], check=True)
    rows, steps, updates = [], 0, 0
    episodes = [m for m in map(json.loads, (out / "metrics.jsonl").read_text().splitlines()) if "charts/eval_return" in m]
    for episode, m in enumerate(episodes):
        steps += int(m["charts/steps"])
        updates += updates_after(budget, episode, int(m["charts/steps"]))
        rows.append({"seed": seed, "learner": "coadapt", "episode": episode, "env_steps": steps, "updates": updates, "eval_return": m["charts/eval_return"]})
    return rows


def write_rows(rows: list[dict], out: Path) -> None:
    """The rows as CSV at ``out``, written to a temp file and renamed into place."""
    tmp = out.with_suffix(out.suffix + ".tmp")
    with open(tmp, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["learner", "seed", "episode", "env_steps", "updates", "eval_return"])
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--budget", choices=sorted(CONFIGS), default="episodes", help="60 episodes of 240 updates, or 20 000 steps of one update each")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the episodes run of walker-sb3.md used 2; beside other work 1 is faster)")
    parser.add_argument("--coadapt", default="target/release/coadapt", help="the coadapt binary")
    parser.add_argument("--out", default="docs/results/walker-sb3.csv")
    args = parser.parse_args()
    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            rows += coadapt_curve(args.coadapt, seed, Path(tmp), args.budget)
            rows += sb3_curve(seed, args.budget, args.threads)
            write_rows(rows, Path(args.out))  # after every seed: a stopped bench keeps them
    # Windows of episodes, or of env steps so far: each point lies behind the same experience.
    key, windows = ("episode", ((0, 20), (20, 40), (40, 60))) if args.budget == "episodes" else ("env_steps", ((0, 5000), (5000, 10_000), (10_000, 15_000), (15_000, 10**9)))
    for learner in ("coadapt", "sb3"):
        for lo, hi in windows:
            sel = [r for r in rows if r["learner"] == learner and lo <= r[key] < hi]
            per_seed = [np.mean([r["eval_return"] for r in sel if r["seed"] == s]) for s in args.seeds]
            print(f"{learner:8} {key} {lo}-{hi}: eval return {np.mean(per_seed):7.1f} (seeds {', '.join(f'{v:.1f}' for v in per_seed)})")


if __name__ == "__main__":
    main()
