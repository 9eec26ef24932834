# SPDX-License-Identifier: GPL-3.0-or-later
"""map() on a simulated run against its ground-truth poses, from memory and from a folder of files."""
import numpy as np
import pytest

import slidemap
from conftest import pose_error, relative_pose


def aligned_to_first(poses):
    """Poses expressed relative to the first one (the map's frame is the first scan's)."""
    return np.linalg.inv(poses[0]) @ poses


@pytest.fixture(scope="module")
def mapped(tunnel_run):
    stages = []
    r = slidemap.map(tunnel_run.scans, progress=lambda stage, done, total: stages.append(stage))
    return r, stages


def test_map_poses_match_the_truth(mapped, tunnel_run):
    r, stages = mapped
    n = len(tunnel_run.scans)
    assert r.poses.shape == (n, 4, 4) and r.odometry_poses.shape == (n, 4, 4)
    truth = aligned_to_first(tunnel_run.poses)
    est = aligned_to_first(r.poses)
    for i in range(1, n):
        t_err, r_err = pose_error(relative_pose(est, i - 1, i), relative_pose(truth, i - 1, i))
        assert t_err < 0.10 and np.degrees(r_err) < 3.0, (i, t_err)
    assert r.scan_status[0] == "first" and all(s == "ok" for s in r.scan_status[1:])
    assert len(r.edges) >= n - 1
    for e in r.edges:
        assert e["base"] < e["scan"] and e["T_base_scan"].shape == (4, 4)
    assert "pairs" in stages


def test_map_cloud(mapped, tunnel_run):
    r, _ = mapped
    n = len(tunnel_run.scans)
    assert len(r.map) > 1000 and r.map_scan.shape == (len(r.map),) and r.map_colour.shape == (len(r.map), 3)
    assert set(np.unique(r.map_scan)) <= set(range(n))
    # Map points of scan i are scan i's points moved by its pose (voxel centres are the first point in).
    i = int(r.map_scan[len(r.map) // 2])
    T = r.poses[i]
    mine = r.map.points[r.map_scan == i].astype(float)
    back = (mine - T[:3, 3]) @ T[:3, :3]
    scan = tunnel_run.scans[i].points.astype(float)
    for p in back[:: max(1, len(back) // 50)]:
        assert np.min(np.linalg.norm(scan - p, axis=1)) < 1e-3


def test_map_from_a_folder_is_the_same(tmp_path, mapped, tunnel_run):
    for i, scan in enumerate(tunnel_run.scans):
        slidemap.write_cloud(tmp_path / f"scan_{i}.pcd", scan)
    (tmp_path / "notes.txt").write_text("not a scan\n")
    r = slidemap.map(tmp_path)
    assert [f.rsplit("/", 1)[-1] for f in r.files] == [f"scan_{i}.pcd" for i in range(len(tunnel_run.scans))]
    np.testing.assert_allclose(r.poses, mapped[0].poses, atol=1e-9)


def test_map_settings_are_checked(tunnel_run):
    with pytest.raises(ValueError, match="last_k"):
        slidemap.map(tunnel_run.scans, last_kk=2)
    with pytest.raises(slidemap.Error, match="nowhere"):
        slidemap.map("/nowhere/at/all")
