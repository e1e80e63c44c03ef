"""The run API against the CLI: the same loop, the same files, Ctrl-C and resume, results in
pandas and the trained policy."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import gymnasium
import numpy as np
import pandas as pd
import pytest

import coadapt

# Long enough (one design of 40 episodes) for a signal to land inside the loop.
INTERRUPTIBLE = """
seed = 5
env = "half-cheetah"

[designs]
total = 2
presets = 1
episodes_init = 40
episodes = 2
initial_episodes = 1
steps_per_episode = 50
ind_updates = 10
pop_updates = 5

[buffers]
individual_capacity = 10000
ind_batch_from_individual = 58
ind_batch_from_population = 6
pop_batch = 64

[method]
start_states = 4

[method.pso]
particles = 16
iterations = 5

[sac]
q_hidden = [32, 32]
policy_hidden = [32, 32]
"""


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    return coadapt.run(config="smoke", seed=3, out=tmp_path_factory.mktemp("py") / "smoke", progress=False)


def test_run_equals_the_cli_bit_for_bit(cli, smoke_run, tmp_path):
    ran = cli("run", "--config", "smoke", "--seed", "3", "--out", str(tmp_path / "cli"), "--quiet", "--no-report")
    assert ran.returncode == 0, ran.stderr
    assert (smoke_run / "designs.csv").read_bytes() == (tmp_path / "cli" / "designs.csv").read_bytes()
    assert (smoke_run / "DONE").exists()


def test_a_finished_run_writes_its_report_as_the_cli_does(smoke_run):
    """`coadapt run` ends by writing RUN/report/; `coadapt.run` wrote none before."""
    index = smoke_run / "report" / "index.html"
    assert index.is_file()
    assert "coadapt report" in index.read_text()


def test_load_run_reads_designs_metrics_and_config(smoke_run):
    run = coadapt.load_run(smoke_run)
    assert run.config["seed"] == 3 and run.config["env"] == "half-cheetah"
    assert run.config["designs"]["total"] == 3
    assert isinstance(run.designs, pd.DataFrame) and len(run.designs) == 3
    assert list(run.designs["kind"][:1]) == ["preset"]
    np.testing.assert_array_equal(run.designs.loc[0, [f"xi_{i}" for i in range(6)]].to_numpy(float), np.ones(6))
    episodes = run.config["designs"]["episodes_init"] + 2 * run.config["designs"]["episodes"]
    assert [len(r) for r in run.designs["returns"]] == [3, 2, 2]
    assert run.designs["best_return"].tolist() == [max(r) for r in run.designs["returns"]]
    evaluations = run.metrics["charts/eval_return"].dropna()
    assert len(evaluations) == episodes
    np.testing.assert_array_equal(evaluations.to_numpy(np.float32)[-2:], np.float32(run.designs["returns"].iloc[-1]))


def test_load_policy_is_a_deterministic_callable(smoke_run):
    policy = coadapt.load_policy(smoke_run)
    env = gymnasium.make("coadapt/HalfCheetah-v0", design=policy.design)
    obs, info = env.reset(seed=0)
    action = policy(obs, info["design"])
    assert action.shape == (6,) and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
    np.testing.assert_array_equal(action, policy(obs, info["design"]))
    np.testing.assert_array_equal(action, policy(obs))
    batch = policy(np.stack([obs, obs * 0.5]), info["design"])
    assert batch.shape == (2, 6)
    np.testing.assert_array_equal(batch[0], action)
    for _ in range(50):
        obs, *_ = env.step(policy(obs, info["design"]))
    with pytest.raises(ValueError, match=r"rows of 23 values"):
        policy(np.zeros(23, np.float32), info["design"])


def test_bad_configs_raise_value_error_with_the_cli_message(cli, tmp_path):
    ran = cli("run", "--config", "no-such-preset", "--out", str(tmp_path / "cli"))
    assert ran.returncode == 2
    with pytest.raises(ValueError) as raised:
        coadapt.run(config="no-such-preset", out=tmp_path / "py")
    assert str(raised.value) == ran.stderr.strip().removeprefix("error: ")
    bad = tmp_path / "bad.toml"
    bad.write_text("[designs]\ntotal = 0\n")
    ran = cli("run", "--config", str(bad), "--out", str(tmp_path / "cli2"))
    with pytest.raises(ValueError) as raised:
        coadapt.run(config=str(bad), out=tmp_path / "py2")
    assert str(raised.value) == ran.stderr.strip().removeprefix("error: ")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_signal_checkpoints_and_resume_finishes_the_same_run(tmp_path, signum):
    """Ctrl-C raises KeyboardInterrupt with the way to continue; SIGTERM (a scheduler's stop)
    exits with 143 as the CLI does, the way to continue on stderr. Before SIGTERM was handled,
    it killed the process mid-episode with no checkpoint since the design's start."""
    config = tmp_path / "interruptible.toml"
    config.write_text(INTERRUPTIBLE)
    out = tmp_path / "interrupted"
    # A child of a background job inherits SIGINT ignored, and Python then installs no
    # KeyboardInterrupt handler: restore it, so that the test does not depend on how it was started.
    script = (
        "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); import coadapt; "
        f"coadapt.run(config={str(config)!r}, out={str(out)!r}, progress=False, report=False)"
    )
    child = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True)
    metrics = out / "metrics.jsonl"
    while child.poll() is None and not (metrics.exists() and metrics.read_text().count("\n") >= 2):
        time.sleep(0.01)
    assert child.poll() is None, "the run ended before it could be interrupted"
    child.send_signal(signum)
    _, stderr = child.communicate(timeout=120)
    hint = f"stopped after a checkpoint; continue with coadapt.resume('{out}')"
    if signum == signal.SIGINT:
        assert child.returncode != 0
        assert f"KeyboardInterrupt: {hint}" in stderr
    else:
        assert child.returncode == 128 + signal.SIGTERM, stderr
        assert hint in stderr
    assert any((out / "checkpoints").iterdir())
    assert not (out / "DONE").exists()

    coadapt.resume(out, progress=False, report=False)
    whole = coadapt.run(config=str(config), out=tmp_path / "whole", progress=False, report=False)
    assert (out / "designs.csv").read_bytes() == (whole / "designs.csv").read_bytes()
    with pytest.raises(ValueError, match="finished"):
        coadapt.resume(out, progress=False)
