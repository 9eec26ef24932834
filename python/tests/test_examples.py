# SPDX-License-Identifier: GPL-3.0-or-later
"""The scripts of examples/ run (on small inputs) and their answers hold against the ground truth."""
import csv
import json
import os
import subprocess
import sys

import numpy as np

import slidemap
from conftest import pose_error, relative_pose

EXAMPLES = os.path.join(os.path.dirname(__file__), "..", "..", "examples")


def run(script, *args):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, os.path.join(EXAMPLES, script), *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=600)


def test_axis_study(tmp_path):
    p = run("axis_study.py", "--scans", 2, "--methods", "slices,pca", "--out", tmp_path)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "axis_study.png").stat().st_size > 10000
    rows = list(csv.DictReader(open(tmp_path / "axis_study.csv")))
    assert len(rows) == 4 and {r["method"] for r in rows} == {"slices", "pca"}
    slices = [float(r["mean_m"]) for r in rows if r["method"] == "slices"]
    assert all(r["status"] == "ok" for r in rows if r["method"] == "slices")
    assert np.mean(slices) < 0.10  # against the simulator's true centreline
    assert json.load(open(tmp_path / "axis_study.json"))["scans"] == 2


def test_register_pair(tmp_path, tunnel_run):
    a, b = tmp_path / "base.pcd", tmp_path / "new.ply"
    slidemap.write_cloud(a, tunnel_run.scans[0])
    slidemap.write_cloud(b, tunnel_run.scans[1])
    aligned = tmp_path / "aligned.pcd"
    p = run("register_pair.py", a, b, "--json", "--aligned", aligned, "--set", "fusion.icp.max_iterations=20")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    T = np.array(out["transform"])
    t_err, r_err = pose_error(T, relative_pose(tunnel_run.poses, 0, 1))
    assert out["status"] == "ok" and t_err < 0.10 and np.degrees(r_err) < 3.0
    moved = slidemap.read_cloud(aligned).points
    expected = tunnel_run.scans[1].points.astype(float) @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(moved, expected, atol=1e-4)
    # A wrong key is reported with the nearest valid one, and the script fails.
    p = run("register_pair.py", a, b, "--set", "fusion.icp.max_iteration=3")
    assert p.returncode != 0 and "max_iterations" in p.stderr
    # The plain output.
    p = run("register_pair.py", a, b, "--method", "icp")
    assert "T_base_new" in p.stdout
