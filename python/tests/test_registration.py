# SPDX-License-Identifier: GPL-3.0-or-later
"""register() on simulated pairs against their ground-truth poses, and against the command line."""
import json
import subprocess

import numpy as np
import pytest

import slidemap
from conftest import pose_error, relative_pose


def test_fusion_recovers_the_true_pose(tunnel_run):
    T_true = relative_pose(tunnel_run.poses, 0, 1)
    r = slidemap.register(tunnel_run.scans[0], tunnel_run.scans[1])
    assert r.registered and r.status == "ok", r.message
    t_err, r_err = pose_error(r.transform, T_true)
    assert t_err < 0.10 and np.degrees(r_err) < 3.0
    assert r.transform.shape == (4, 4)
    # Every verified hypothesis is listed; exactly one is chosen, and it is the answer.
    chosen = [h for h in r.hypotheses if h["chosen"]]
    assert len(chosen) == 1
    np.testing.assert_allclose(chosen[0]["transform"], r.transform, atol=1e-12)
    for h in r.hypotheses:
        assert {"source", "transform", "fit", "free_space", "score", "chosen"} <= set(h)
        assert h["source"] in ("prior", "slide", "identity", "features")
    assert r.time_ms["total"] > 0 and r.time_ms["axis"] >= 0
    assert r.base_axis.ok and r.new_axis.ok


def test_icp_from_a_perturbed_truth(tunnel_run):
    T_true = relative_pose(tunnel_run.poses, 1, 2)
    c, s = np.cos(np.radians(3)), np.sin(np.radians(3))
    perturb = np.array([[c, -s, 0, 0.2], [s, c, 0, -0.1], [0, 0, 1, 0.05], [0, 0, 0, 1]])
    r = slidemap.register(tunnel_run.scans[1], tunnel_run.scans[2], method="icp", init=T_true @ perturb)
    assert r.registered
    t_err, r_err = pose_error(r.transform, T_true)
    assert t_err < 0.10 and np.degrees(r_err) < 3.0
    assert r.refine["converged"]


@pytest.mark.parametrize("base,new", [(1, 2), (2, 3)])
def test_later_pairs(tunnel_run, base, new):
    T_true = relative_pose(tunnel_run.poses, base, new)
    r = slidemap.register(tunnel_run.scans[base], tunnel_run.scans[new])
    assert r.registered and r.status == "ok", r.message
    t_err, r_err = pose_error(r.transform, T_true)
    assert t_err < 0.10 and np.degrees(r_err) < 3.0


@pytest.mark.parametrize("base,new", [(1, 0), (2, 1), (3, 2)])
def test_reversed_pairs_are_right_or_flagged(tunnel_run, base, new):
    # The earlier scan registered to the later one (the forward-looking scanner saw less of it): the
    # answer must be right unless its status says otherwise, and a flagged answer names its rival.
    T_true = relative_pose(tunnel_run.poses, base, new)
    r = slidemap.register(tunnel_run.scans[base], tunnel_run.scans[new])
    t_err, r_err = pose_error(r.transform, T_true)
    if r.status == "ok":
        assert t_err < 0.10 and np.degrees(r_err) < 3.0
    else:
        assert r.message
    if r.status == "ambiguous":
        assert r.runner_up is not None and any(h["runner_up"] for h in r.trials)


def test_same_answer_as_the_command_line(tmp_path, exe, tunnel_run):
    a, b = tmp_path / "a.pcd", tmp_path / "b.pcd"
    slidemap.write_cloud(a, tunnel_run.scans[2])
    slidemap.write_cloud(b, tunnel_run.scans[3])
    cli = subprocess.run([exe, "register", str(a), str(b), "--json"], capture_output=True, text=True)
    assert cli.returncode in (0, 3), cli.stderr
    j = json.loads(cli.stdout)
    r = slidemap.register(a, b)  # paths are read with read_cloud
    assert r.status == j["status"]
    np.testing.assert_allclose(r.transform, np.array(j["transform"]), atol=1e-9)
    assert len(r.hypotheses) == len(j["hypotheses"])
    T_true = relative_pose(tunnel_run.poses, 2, 3)
    assert pose_error(r.transform, T_true)[0] < 0.10


def test_bad_init_is_rejected(tunnel_run):
    with pytest.raises(slidemap.Error, match="init"):
        slidemap.register(tunnel_run.scans[0], tunnel_run.scans[1], method="icp", init=np.ones((4, 4)))
    with pytest.raises(slidemap.Error, match="4x4"):
        slidemap.register(tunnel_run.scans[0], tunnel_run.scans[1], method="icp", init=np.eye(3))
