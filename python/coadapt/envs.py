"""Gymnasium environments over coadapt's bodies: one body with a design space
(:class:`CoadaptEnv`) and a batch of bodies with their own designs (:class:`DesignBatchEnv`)."""

from __future__ import annotations

import os
from typing import Any, Optional, Sequence, Union

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._native import core

#: Seeds drawn for episodes that :meth:`CoadaptEnv.reset` starts without one.
_SEED_BOUND = 2**63

DesignLike = Union[Sequence[float], np.ndarray]


def design_space(env: str) -> spaces.Box:
    """The design space of body ``env`` (``"half-cheetah"``, ``"walker2d"``, …, or a path to a
    body spec) as a ``float32`` Box; its limb names are in the :func:`design_names` of the
    same env."""
    _, lower, upper, _ = core.design_space(env)
    return spaces.Box(np.array(lower, np.float32), np.array(upper, np.float32), dtype=np.float32)


def design_names(env: str) -> list[str]:
    """Limb names of body ``env``, in the order of ξ."""
    return list(core.design_space(env)[0])


def _observation_space(env: str, robot_dim: int, with_design: bool) -> spaces.Box:
    """``robot_dim`` unbounded robot values, then (with ``with_design``) ξ within its bounds."""
    robot = np.full(robot_dim, np.inf, np.float32)
    if not with_design:
        return spaces.Box(-robot, robot, dtype=np.float32)
    xi = design_space(env)
    return spaces.Box(np.concatenate([-robot, xi.low]), np.concatenate([robot, xi.high]), dtype=np.float32)


def _body(env: str, body: Optional[Union[str, "os.PathLike[str]"]]) -> str:
    """The body to build: a spec file given as ``body`` (``coadapt/Body-v0``), else ``env``."""
    if body is not None:
        return os.fspath(body)
    if not env:
        raise ValueError("coadapt/Body-v0 needs body=\"path/to/body.toml\", a body spec file")
    return env


def _action_space(action_dim: int) -> spaces.Box:
    return spaces.Box(-1.0, 1.0, (action_dim,), dtype=np.float32)


def _draw_seed(rng: np.random.Generator) -> int:
    """The seed of the next unseeded episode, from the env's Gymnasium RNG."""
    return int(rng.integers(_SEED_BOUND))


class CoadaptEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """One coadapt body with a design ξ (limb-length scale factors), stepped in Rust.

    Made by ``gymnasium.make("coadapt/HalfCheetah-v0", design=[1.2] * 6)``, or for a body
    spec of one's own ``gymnasium.make("coadapt/Body-v0", body="my-robot.toml", design=…)``.
    Physics: MuJoCo 3.17; the step, episode length, reward and termination are the body
    spec's (``bodies/*.toml``: the cheetah's reward is max(x-velocity / 10, 0), the walker's
    Gymnasium's Walker2d-v5 reward). Actions outside [-1, 1] are clipped; non-finite ones
    raise ``ValueError``, as do designs outside :attr:`design_space` and bad spec fields (the
    CLI's messages). No NaN leaves :meth:`step`: an unstable simulation truncates the episode
    (counted in ``info["instabilities"]``).

    Args:
        env: the body's name (``"half-cheetah"``, ``"walker2d"``, ``"hopper"``, ``"ant"``, …)
            or a path to a body spec.
        design: ξ, or ``None`` for the unscaled body.
        design_in_obs: append ξ to the observation, as the co-adaptation loop does (its
            policies and critics take it).
        render_mode: ``None`` or ``"rgb_array"`` (the env's own rasteriser, 640 × 320).
        body: a body spec file; overrides ``env`` (``coadapt/Body-v0`` requires it).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 60}

    def __init__(
        self,
        env: str = "half-cheetah",
        design: Optional[DesignLike] = None,
        design_in_obs: bool = False,
        render_mode: Optional[str] = None,
        body: Optional[Union[str, "os.PathLike[str]"]] = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r}; expected None or 'rgb_array'")
        env = _body(env, body)
        xi = None if design is None else [float(x) for x in np.asarray(design, np.float64).ravel()]
        self._core = core.Env(env, xi, design_in_obs)
        self.env_name = env
        self.render_mode = render_mode
        self.design_in_obs = design_in_obs
        #: The design space: a ``float32`` Box with the bounds of ξ.
        self.design_space = design_space(env)
        #: Limb names, in the order of ξ.
        self.design_names = design_names(env)
        robot_dim = self._core.obs_dim - (len(self.design_names) if design_in_obs else 0)
        self.observation_space = _observation_space(env, robot_dim, design_in_obs)
        self.action_space = _action_space(self._core.action_dim)
        self.dt = self._core.dt
        # Playback at the simulated rate (Gymnasium reads this for videos).
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        self._design = self._design_array()

    @property
    def design(self) -> np.ndarray:
        """The current design ξ (a read-only ``float32`` array)."""
        return self._design

    def set_design(self, xi: DesignLike) -> None:
        """Rebuilds the body for design ``xi`` (between episodes: call :meth:`reset` next).
        Raises ``ValueError`` naming the limb and bound when ``xi`` is outside the space."""
        self._core.set_design([float(x) for x in np.asarray(xi, np.float64).ravel()])
        self._design = self._design_array()

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts an episode. ``seed`` gives the same initial state every time (and seeds the
        seeds of later unseeded resets); ``options={"design": xi}`` changes the design first."""
        super().reset(seed=seed)
        if options and "design" in options:
            self.set_design(options["design"])
        episode_seed = seed if seed is not None else _draw_seed(self.np_random)
        return self._core.reset(episode_seed), self._info(self._core.instabilities)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step of :attr:`dt` seconds: ``(obs, reward, terminated, truncated, info)``; ``info`` holds
        the design and the count of unstable episodes."""
        obs, reward, terminated, truncated, instabilities = self._core.step(np.ascontiguousarray(action, np.float32))
        return obs, reward, terminated, truncated, self._info(instabilities)

    def render(self) -> Optional[np.ndarray]:
        """The body as a ``(320, 640, 3)`` ``uint8`` RGB image in ``"rgb_array"`` mode."""
        if self.render_mode == "rgb_array":
            return self._core.render_rgb()
        return None

    def _info(self, instabilities: int) -> dict[str, Any]:
        # A copy each time: Gymnasium's checker wants no object shared between two calls.
        return {"design": self._design.copy(), "instabilities": instabilities}

    def _design_array(self) -> np.ndarray:
        xi = np.array(self._core.design, np.float32)
        xi.flags.writeable = False
        return xi


class DesignBatchEnv(VectorEnv):
    """N bodies of one kind with N (possibly different) designs, stepped together in Rust in
    parallel with the GIL released: a ``gymnasium.vector.VectorEnv`` with next-step autoreset
    (Gymnasium's default). Its results equal a ``SyncVectorEnv`` of N :class:`CoadaptEnv` with
    the same designs and seeds; a step creates no Python object per body.

    Made by ``gymnasium.make_vec("coadapt/HalfCheetah-v0", num_envs=N,
    vectorization_mode="vector_entry_point", designs=…)`` or directly.

    Args:
        env: the body's name, or a path to a body spec.
        designs: ``(N, design_dim)`` designs, one per body (or ``None`` with ``num_envs``: the
            unscaled body N times).
        num_envs: N, when ``designs`` is ``None``.
        design_in_obs: append each body's ξ to its observation.
        copy: return copies of the result arrays (as ``SyncVectorEnv(copy=True)``); without it
            each step overwrites the arrays the previous one returned.
        max_episode_steps: the time limit ``make_vec`` passes from the registration; the
            bodies truncate at their own limit, so only that (or ``None``) is accepted.
        body: a body spec file; overrides ``env`` (``coadapt/Body-v0`` requires it).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        env: str = "half-cheetah",
        designs: Optional[Union[Sequence[DesignLike], np.ndarray]] = None,
        num_envs: Optional[int] = None,
        design_in_obs: bool = False,
        copy: bool = True,
        max_episode_steps: Optional[int] = None,
        body: Optional[Union[str, "os.PathLike[str]"]] = None,
    ) -> None:
        env = _body(env, body)
        if designs is None:
            if num_envs is None:
                raise ValueError("give designs (one row per body) or num_envs")
            designs = np.tile(np.array(core.design_space(env)[3], np.float32), (num_envs, 1))
        designs = np.ascontiguousarray(designs, np.float32)
        if designs.ndim != 2 or (num_envs is not None and designs.shape[0] != num_envs):
            raise ValueError(f"designs must be (num_envs, design_dim), got shape {designs.shape}")
        self._core = core.BatchEnv(env, designs)
        limit = self._core.max_episode_steps
        if max_episode_steps not in (None, limit):
            raise ValueError(f"max_episode_steps={max_episode_steps}: the bodies truncate their episodes at {limit} steps")
        self.env_name = env
        self.num_envs = self._core.num_envs
        self.design_in_obs = design_in_obs
        self.copy = copy
        robot_dim = self._core.obs_dim - len(design_names(env))
        self.single_observation_space = _observation_space(env, robot_dim, design_in_obs)
        self.single_action_space = _action_space(self._core.action_dim)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        #: The design space of one body.
        self.design_space = design_space(env)
        n, obs_len = self.num_envs, self.single_observation_space.shape[0]
        self._obs = np.zeros((n, self._core.obs_dim), np.float32)
        self._obs_view = self._obs[:, :obs_len]
        self._rewards = np.zeros(n, np.float64)
        self._terminated = np.zeros(n, np.bool_)
        self._truncated = np.zeros(n, np.bool_)
        self._seeds = np.zeros(n, np.uint64)
        self._rngs = [seeding.np_random()[0] for _ in range(n)]
        self._ended = False

    @property
    def designs(self) -> np.ndarray:
        """The designs, ``(N, design_dim)``."""
        return self._core.designs()

    def set_designs(self, designs: Union[Sequence[DesignLike], np.ndarray]) -> None:
        """Rebuilds every body for its row of ``designs`` (call :meth:`reset` next). Raises
        ``ValueError`` naming the body, limb and bound of a rejected row; then nothing changes."""
        self._core.set_designs(np.ascontiguousarray(designs, np.float32))

    def reset(
        self,
        *,
        seed: Optional[Union[int, Sequence[Optional[int]]]] = None,
        options: Optional[dict[str, Any]] = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Resets every body: body i with ``seed + i`` (or ``seed[i]``), as ``SyncVectorEnv``
        seeds its envs; ``options={"designs": …}`` changes the designs first."""
        if options and "designs" in options:
            self.set_designs(options["designs"])
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"got {len(seeds)} seeds for {self.num_envs} envs")
        for i, s in enumerate(seeds):
            if s is not None:
                self._rngs[i] = seeding.np_random(s)[0]
        episode_seeds = [s if s is not None else _draw_seed(self._rngs[i]) for i, s in enumerate(seeds)]
        self._core.reset(episode_seeds, self._obs)
        self._ended = False
        return self._out(self._obs_view), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every body; a body whose episode ended at the previous step is reset
        instead (reward 0, not done) with the next seed of its RNG."""
        if self._ended:
            for i in np.flatnonzero(self._terminated | self._truncated):
                self._seeds[i] = _draw_seed(self._rngs[i])
        actions = np.ascontiguousarray(actions, np.float32).reshape(self.num_envs, -1)
        ended = self._core.step(actions, self._seeds, self._obs, self._rewards, self._terminated, self._truncated)
        self._ended = ended > 0
        return (
            self._out(self._obs_view),
            self._out(self._rewards),
            self._out(self._terminated),
            self._out(self._truncated),
            {},
        )

    def _out(self, array: np.ndarray) -> np.ndarray:
        return array.copy() if self.copy else array
