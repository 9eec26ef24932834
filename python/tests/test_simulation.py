# SPDX-License-Identifier: GPL-3.0-or-later
"""simulate() in memory against `slidemap simulate` on disk, and its scans against the world."""
import subprocess

import numpy as np

import slidemap


def test_the_run_is_the_command_lines(tmp_path, exe, tunnel_run):
    out = tmp_path / "sim"
    subprocess.run([exe, "simulate", "tunnel", "--out", str(out), "--seed", "1", "--scans", "4", "--forward"],
                   check=True, capture_output=True)
    kitti = np.loadtxt(out / "poses_kitti.txt").reshape(-1, 3, 4)
    np.testing.assert_allclose(tunnel_run.poses[:, :3, :], kitti, atol=1e-6)
    for i, scan in enumerate(tunnel_run.scans):
        disk = slidemap.read_cloud(out / "scans" / f"scan_{i:03d}.pcd")
        np.testing.assert_array_equal(disk.points, scan.points)
        np.testing.assert_array_equal(disk.intensity, scan.intensity)


def test_scans_lie_in_the_tunnel(tunnel_run):
    assert len(tunnel_run.scans) == 4 and tunnel_run.poses.shape == (4, 4, 4)
    line = tunnel_run.centerlines[0]["points"]
    for T, scan in zip(tunnel_run.poses, tunnel_run.scans):
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
        world = scan.points[::50].astype(float) @ T[:3, :3].T + T[:3, 3]
        # Distance to the nearest centreline sample: the tunnel is 1.2 m wide and 1.8 m high
        # (plus its side passage, whose points are farther from the main line).
        d = np.min(np.linalg.norm(world[:, None, :] - line[None, ::5, :], axis=2), axis=1)
        assert np.median(d) < 1.2
        assert len(scan) > 1000


def test_seeds_and_settings(tunnel_run):
    other = slidemap.simulate("tunnel", seed=2, path={"scans": 1, "up_and_back": False})
    assert not np.allclose(other.poses[0], tunnel_run.poses[0])
    hall = slidemap.simulate("hall", seed=1, path={"scans": 1}, world_config={"length_m": 30.0})
    assert len(hall.scans) == 1 and hall.world == "hall"
