"""The design-batch vector env against Gymnasium's own `SyncVectorEnv` of single envs."""

from __future__ import annotations

import gc
import os
import select
import signal
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from gymnasium.vector.utils import batch_space

import coadapt

DESIGNS = {
    "walker2d": [[1.0] * 6, [0.6, 1.4, 0.8, 1.2, 0.7, 1.3], [1.5] * 6, [0.5] * 6],
    "half-cheetah": [[1.0] * 6, [1.9, 0.8, 1.5, 1.1, 2.0, 0.9]],
}
IDS = {"walker2d": "coadapt/Walker2d-v0", "half-cheetah": "coadapt/HalfCheetah-v0"}


def sync_env(name: str, design_in_obs: bool) -> SyncVectorEnv:
    return SyncVectorEnv(
        [lambda d=d: gymnasium.make(IDS[name], design=d, design_in_obs=design_in_obs) for d in DESIGNS[name]]
    )


@pytest.mark.parametrize(
    "name, steps, design_in_obs",
    # The walker falls under random actions (terminations); the cheetah runs into the
    # 1000-step time limit (truncations); both are reset on the next step.
    [("walker2d", 600, False), ("half-cheetah", 1100, True)],
)
def test_equals_sync_vector_env_step_by_step(name, steps, design_in_obs):
    ours = coadapt.DesignBatchEnv(name, DESIGNS[name], design_in_obs=design_in_obs)
    theirs = sync_env(name, design_in_obs)
    assert ours.metadata["autoreset_mode"] == theirs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert ours.single_observation_space == theirs.single_observation_space
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    a, _ = ours.reset(seed=11)
    b, _ = theirs.reset(seed=11)
    np.testing.assert_array_equal(a, b)
    theirs.action_space.seed(5)
    ended = 0
    for _ in range(steps):
        actions = theirs.action_space.sample()
        mine, reference = ours.step(actions), theirs.step(actions)
        for x, y in zip(mine[:4], reference[:4]):
            assert x.dtype == y.dtype
            np.testing.assert_array_equal(x, y)
        ended += int((mine[2] | mine[3]).sum())
    assert ended >= len(DESIGNS[name]), "every body went through an autoreset"
    # Unseeded resets continue each body's seed stream, as the single envs' do.
    np.testing.assert_array_equal(ours.reset()[0], theirs.reset()[0])


def test_make_vec_spaces_and_design_changes():
    designs = np.array(DESIGNS["walker2d"], np.float32)
    envs = gymnasium.make_vec("coadapt/Walker2d-v0", num_envs=4, vectorization_mode="vector_entry_point", designs=designs)
    assert isinstance(envs, coadapt.DesignBatchEnv) and envs.num_envs == 4
    assert envs.observation_space == batch_space(envs.single_observation_space, 4)
    np.testing.assert_array_equal(envs.designs, designs)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, 17) and obs.dtype == np.float32
    envs.set_designs(designs[::-1])
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        envs.step(np.zeros((4, 6), np.float32))
    obs, _ = envs.reset(seed=0)
    single, _ = gymnasium.make("coadapt/Walker2d-v0", design=designs[3]).reset(seed=0)
    np.testing.assert_array_equal(obs[0], single)
    np.testing.assert_array_equal(envs.designs, designs[::-1])


def test_errors_name_the_body():
    envs = coadapt.DesignBatchEnv("half-cheetah", DESIGNS["half-cheetah"])
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"^env 1: design value `bthigh` = 3 is outside its bounds \[0.8, 2\]$"):
        envs.set_designs([[1.0] * 6, [3.0] + [1.0] * 5])
    np.testing.assert_array_equal(envs.designs, np.float32(DESIGNS["half-cheetah"])), "a rejected row changes nothing"
    actions = np.zeros((2, 6), np.float32)
    actions[1, 4] = np.inf
    with pytest.raises(ValueError, match=r"^env 1: action value 4 is inf; actions must be finite"):
        envs.step(actions)
    with pytest.raises(ValueError, match="designs must be"):
        coadapt.DesignBatchEnv("half-cheetah", [1.0] * 6)


def test_without_copies_a_step_creates_no_arrays():
    """`copy=False` returns the batch's own buffers, filled in place by Rust."""
    envs = coadapt.DesignBatchEnv("half-cheetah", num_envs=3, copy=False)
    envs.reset(seed=0)
    first = envs.step(np.zeros((3, 6), np.float32))
    second = envs.step(np.ones((3, 6), np.float32))
    for x, y in zip(first[:4], second[:4]):
        assert x is y


def _read_until_closed(fd: int, timeout: float) -> bytes:
    """Everything written to pipe ``fd`` until its writer closes it; fails after ``timeout``
    seconds without data (a hung writer)."""
    data = b""
    while True:
        ready, _, _ = select.select([fd], [], [], timeout)
        assert ready, f"nothing from the child in {timeout} s"
        chunk = os.read(fd, 1 << 16)
        if not chunk:
            return data
        data += chunk


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_a_forked_batch_steps_in_both_processes():
    """A batch forked after stepping (multiprocessing's default on Linux) keeps stepping in
    the child, which has none of the parent's threads, exactly as in the parent, and the
    child can drop it (joining the parent's threads there panicked)."""
    envs = coadapt.DesignBatchEnv("half-cheetah", DESIGNS["half-cheetah"] * 8)
    envs.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, (60, envs.num_envs, 6)).astype(np.float32)
    for a in actions[:10]:
        envs.step(a)
    read, write = os.pipe()
    with warnings.catch_warnings():
        # Python 3.12+ warns when a process with threads forks.
        warnings.simplefilter("ignore", DeprecationWarning)
        pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.close(read)
            for a in actions[10:]:
                obs = envs.step(a)[0]
            # Dropping the batch must not touch the threads the child lacks (a panic there is
            # "unraisable": Python reports it to this hook and goes on).
            unraisable: list = []
            sys.unraisablehook = unraisable.append
            del envs
            gc.collect()
            assert not unraisable, unraisable
            os.write(write, obs.tobytes())
            code = 0
        finally:
            os._exit(code)
    os.close(write)
    for a in actions[10:]:
        obs = envs.step(a)[0]
    try:
        child = _read_until_closed(read, timeout=60)
    except AssertionError:
        os.kill(pid, signal.SIGKILL)
        raise
    finally:
        os.close(read)
        _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    np.testing.assert_array_equal(np.frombuffer(child, np.float32).reshape(obs.shape), obs)
