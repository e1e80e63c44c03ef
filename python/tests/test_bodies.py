"""Bodies as data: a user's body spec through Gymnasium, its errors as ValueError, and the
exported MJCF (a run's best/body.xml, `env show --out body.xml`) loaded by MuJoCo's own
Python bindings with the env's geometry."""

from __future__ import annotations

import json

import gymnasium
import mujoco
import numpy as np
import pytest

import coadapt
from conftest import ROOT
from test_envs import checked

CRAWLER = ROOT / "examples" / "bodies" / "crawler.toml"


def test_a_users_spec_passes_gymnasiums_checker():
    env = gymnasium.make(coadapt.BODY_ID, body=str(CRAWLER), design=[1.5, 0.7, 1.2, 1.9])
    assert checked(env) == []
    assert env.unwrapped.design_names == ["front_thigh", "front_shin", "back_thigh", "back_shin"]
    obs, info = env.reset(seed=1)
    # 4 hinges: angles and speeds, then the planar root's 5 values.
    assert obs.shape == (13,) and env.action_space.shape == (4,)
    np.testing.assert_array_equal(info["design"], np.float32([1.5, 0.7, 1.2, 1.9]))


def test_body_v0_without_a_body_and_bad_specs_raise_value_error(tmp_path):
    with pytest.raises(ValueError, match="needs body="):
        gymnasium.make(coadapt.BODY_ID)
    bad = tmp_path / "bad.toml"
    bad.write_text(CRAWLER.read_text().replace("bounds = [0.5, 2.0]", "bounds = [2.0, 0.5]", 1).replace('file = "crawler.xml"', f'file = "{CRAWLER.parent / "crawler.xml"}"'))
    with pytest.raises(ValueError, match=r"`design\[0\]\.bounds`"):
        gymnasium.make(coadapt.BODY_ID, body=bad)


def same_geometry(path, env: str, design) -> None:
    """The MJCF file at `path`, loaded by MuJoCo's Python bindings, has the geometry of the
    env's own model of `design`."""
    model = mujoco.MjModel.from_xml_path(str(path))
    geom_size, geom_pos, body_pos, body_mass = coadapt._native.core.geometry(env, [float(x) for x in design])
    np.testing.assert_allclose(model.geom_size, geom_size, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.geom_pos, geom_pos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.body_pos, body_pos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.body_mass, body_mass, rtol=1e-12)


def test_a_runs_best_body_xml_loads_in_mujoco_with_the_envs_geometry(tmp_path):
    run = coadapt.run(config="smoke", seed=5, out=tmp_path / "smoke", progress=False, report=False)
    best = json.loads((run / "best" / "design.json").read_text())
    same_geometry(run / "best" / "body.xml", "half-cheetah", best["xi"])


@pytest.mark.parametrize("env", ["half-cheetah", "walker2d", "hopper", "ant", str(CRAWLER)])
def test_env_show_writes_the_mjcf_of_a_design(cli, tmp_path, env):
    upper = coadapt.design_space(env).high
    design = ",".join(f"{x:g}" for x in upper)
    out = tmp_path / "body.xml"
    shown = cli("env", "show", "--env", env, "--design", design, "--out", str(out))
    assert shown.returncode == 0, shown.stderr
    same_geometry(out, env, upper)
    assert coadapt.mjcf(env, upper) == out.read_text()
