"""coadapt: co-adaptation of robot morphology and controller, from Python.

- Gymnasium environments with a design space, registered on import::

      import gymnasium, coadapt
      env = gymnasium.make("coadapt/HalfCheetah-v0", design=[1.2] * 6)

  (also ``coadapt/HalfCheetahGym-v0``, the cheetah with Gymnasium's joint ranges,
  ``coadapt/Walker2d-v0``, ``coadapt/Walker2dLuck-v0``, ``coadapt/Hopper-v0``,
  ``coadapt/Ant-v0``, and ``coadapt/Body-v0`` for a body spec of one's own:
  ``gymnasium.make("coadapt/Body-v0", body="my-robot.toml")``); ``env.unwrapped.design_space``,
  ``set_design``, the design in ``info``. :class:`DesignBatchEnv` steps N bodies with N
  designs at once. :func:`mjcf` gives the MJCF model of a design.
- The co-adaptation loop of the CLI: :func:`run`, :func:`resume`; its results:
  :func:`load_run` (pandas DataFrames) and :func:`load_policy` (a deterministic callable).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Optional, Union

import gymnasium
import numpy as np
import pandas as pd

from ._native import core
from .envs import CoadaptEnv, DesignBatchEnv, design_names, design_space

__all__ = [
    "CoadaptEnv",
    "DesignBatchEnv",
    "BODY_ID",
    "ENV_IDS",
    "Policy",
    "Run",
    "design_names",
    "design_space",
    "load_policy",
    "load_run",
    "mjcf",
    "random_rollout",
    "resume",
    "run",
]

PathLike = Union[str, "os.PathLike[str]"]

#: Gymnasium id → coadapt body (the env's name in configs and the CLI).
ENV_IDS = {
    "coadapt/HalfCheetah-v0": "half-cheetah",
    "coadapt/HalfCheetahGym-v0": "half-cheetah-gym",
    "coadapt/Walker2d-v0": "walker2d",
    "coadapt/Walker2dLuck-v0": "walker2d-luck",
    "coadapt/Hopper-v0": "hopper",
    "coadapt/Ant-v0": "ant",
}

#: The Gymnasium id of a body spec a user brings: ``make(BODY_ID, body="my-robot.toml")``.
BODY_ID = "coadapt/Body-v0"


def _register() -> None:
    for env_id, name in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                env_id,
                entry_point="coadapt.envs:CoadaptEnv",
                vector_entry_point="coadapt.envs:DesignBatchEnv",
                kwargs={"env": name},
                max_episode_steps=core.Env(name, None, True).max_episode_steps,
            )
    if BODY_ID not in gymnasium.registry:
        # No time limit here: the spec's own episode length truncates its episodes.
        gymnasium.register(
            BODY_ID,
            entry_point="coadapt.envs:CoadaptEnv",
            vector_entry_point="coadapt.envs:DesignBatchEnv",
            kwargs={"env": ""},
        )


_register()


def mjcf(env: str, design: Any) -> str:
    """The MJCF model of body ``env`` (a name or a body spec path) at ``design``: the file a
    run writes as ``best/body.xml``, loadable by ``mujoco.MjModel.from_xml_string``."""
    return core.mjcf(env, [float(x) for x in np.asarray(design, np.float64).ravel()])


def random_rollout(
    env: str, design: Any, seed: int, steps: int, policy_seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Rust library's own rollout of a uniform random policy (``policy_seed``) on body
    ``env`` with ``design`` from ``reset(seed)``, at most ``steps`` steps: ``(obs, actions,
    rewards)``, row t of ``obs`` (ξ included) being what the policy saw before action t."""
    xi = [float(x) for x in np.asarray(design, np.float64).ravel()]
    return core.random_rollout(env, xi, seed, steps, policy_seed)


def run(
    config: str = "cpu",
    seed: Optional[int] = None,
    out: Optional[PathLike] = None,
    progress: bool = True,
    report: bool = True,
) -> Path:
    """Runs one co-adaptation experiment, exactly as ``coadapt run --config CONFIG --seed
    SEED --out OUT`` does, and returns its run directory.

    ``config`` is a TOML file or a preset (``paper``, ``cpu``, ``smoke``, the methods'
    names); ``seed`` overrides its seed; ``out`` defaults to ``runs/<config>-seed<seed>``.
    The loop runs in Rust without the GIL. Ctrl-C stops it at the end of the episode (of the
    design, in its last episode) after a checkpoint and raises ``KeyboardInterrupt``; SIGTERM (a batch scheduler's stop) does the
    same and raises ``SystemExit(143)``, so the interpreter exits as the CLI does. Continue
    with :func:`resume`. A finished run writes its HTML report to ``OUT/report/index.html``
    (``report=False`` skips it). A bad config raises ``ValueError`` with the CLI's message.
    """
    with _sigterm_checkpoints():
        return Path(core.run(config, seed, None if out is None else os.fspath(out), progress, report))


def resume(run_dir: PathLike, progress: bool = True, report: bool = True) -> Path:
    """Continues the unfinished run in ``run_dir`` from its newest checkpoint (``coadapt run
    --resume``) and returns its directory; signals and the report as in :func:`run`."""
    with _sigterm_checkpoints():
        return Path(core.resume(os.fspath(run_dir), progress, report))


@contextlib.contextmanager
def _sigterm_checkpoints() -> Iterator[None]:
    """While a run trains, SIGTERM raises ``SystemExit(128 + 15)`` at the loop's next signal
    check (after every episode), which checkpoints and stops the run, instead of killing the
    process mid-write. Python lets only the main thread set handlers; elsewhere SIGTERM keeps
    its handler."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _exit_on_signal)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _exit_on_signal(signum: int, _frame: Any) -> None:
    raise SystemExit(128 + signum)


@dataclass(frozen=True)
class Run:
    """A run directory's results."""

    #: The run directory.
    path: Path
    #: The resolved config (every field), as in ``config.toml``.
    config: dict[str, Any]
    #: ``designs.csv``: one row per design (index, kind, objective, ``xi_0``…, μ/σ, returns
    #: as a list of floats per design, best and final return, and ``robust_return``: the mean
    #: of the deterministic episodes after the design's training).
    designs: pd.DataFrame
    #: ``metrics.jsonl``: one row per episode (``step``, ``charts/eval_return``, losses, …).
    metrics: pd.DataFrame


def load_run(run_dir: PathLike) -> Run:
    """Reads a run directory (finished or not) into pandas: designs, metrics and config."""
    root = Path(run_dir)
    config = json.loads(core.load_config(os.fspath(root)))
    return Run(path=root, config=config, designs=_read_designs(root / "designs.csv"), metrics=_read_metrics(root / "metrics.jsonl"))


def _read_designs(path: Path) -> pd.DataFrame:
    if not path.exists():
        return pd.DataFrame()
    designs = pd.read_csv(path, dtype={"returns": str, "objective": str}, keep_default_na=False, na_values=[""])
    designs["returns"] = [[float(v) for v in str(r).split(";")] if isinstance(r, str) and r else [] for r in designs["returns"]]
    return designs


def _read_metrics(path: Path) -> pd.DataFrame:
    if not path.exists() or path.stat().st_size == 0:
        return pd.DataFrame()
    return pd.read_json(path, lines=True)


class Policy:
    """A policy trained by a run, as a deterministic callable: ``policy(obs, design) ->
    action`` (tanh of the mean), on NumPy arrays.

    ``obs`` holds the robot values (``(17,)`` or ``(rows, 17)``, without ξ: an env's
    observation with ``design_in_obs=False``); ``design`` is ξ (``(6,)``, or one row per
    observation). Defaults to the design it was trained on.
    """

    def __init__(self, path: PathLike) -> None:
        self._core = core.Policy(os.fspath(path))
        #: The design the policy was trained on.
        self.design = np.array(self._core.design, np.float32)

    def __call__(self, obs: np.ndarray, design: Optional[np.ndarray] = None) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        rows = np.ascontiguousarray(np.atleast_2d(obs))
        xi = self.design if design is None else np.asarray(design, np.float32)
        xi = np.ascontiguousarray(np.broadcast_to(np.atleast_2d(xi), (rows.shape[0], xi.shape[-1])))
        actions = self._core.act(rows, xi)
        return actions[0] if obs.ndim == 1 else actions


def load_policy(run_dir: PathLike) -> Policy:
    """The best policy of a run (``RUN/best/policy.safetensors``; a path to a policy file
    works too)."""
    path = Path(run_dir)
    return Policy(path if path.is_file() else path / "best" / "policy.safetensors")
