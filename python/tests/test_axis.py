# SPDX-License-Identifier: GPL-3.0-or-later
"""detect_axis and slide_images against analytic cases and the simulator's true centreline."""
import numpy as np
import pytest

import slidemap


def cylinder(radius=1.0, length=12.0, n=60000, seed=2):
    """A closed tube along x, centred on the x axis: its axis is exactly y = z = 0."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0, length, n)
    a = rng.uniform(0, 2 * np.pi, n)
    return np.stack([x, radius * np.cos(a), radius * np.sin(a)], axis=1)


@pytest.mark.parametrize("method", ["slices", "pca", "projection"])
def test_cylinder_axis_is_its_centre(method):
    r = slidemap.detect_axis(cylinder(), method)
    assert r.ok, r.message
    curve = r.curve
    assert curve.shape[1] == 3 and len(curve) >= 2
    # Interior points (away from the open ends) lie on the centre line.
    inner = (curve[:, 0] > 1.5) & (curve[:, 0] < 10.5)
    assert inner.any()
    assert np.abs(curve[inner, 1:]).max() < 0.05
    # Tangents are unit and along x; the arc length is the curve's own.
    np.testing.assert_allclose(np.linalg.norm(r.tangents, axis=1), 1.0, atol=1e-9)
    assert np.abs(r.tangents[inner, 0]).min() > 0.99
    steps = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    np.testing.assert_allclose(r.arc_length, np.concatenate([[0], np.cumsum(steps)]), atol=1e-9)
    assert 0.95 < r.tunnel_radius_m < 1.05
    assert r.confidence.shape == (len(curve),) and r.side_branch.shape == (60000,)


def test_slide_images_of_a_cylinder():
    pts = cylinder()
    axis = slidemap.detect_axis(pts, "slices")
    s = slidemap.slide_images(pts, axis, max_radius_m=2.0, rad_bins=20, rot_bins=36, box_spacing_m=0.5,
                              blur="None", normalize=False, extend_axis_m=0)
    assert s.images.shape == (len(s.s_m), 20, 36)
    np.testing.assert_allclose(np.diff(s.s_m), 0.5, atol=1e-9)
    # Box centres lie on the cylinder's axis, 0.5 m apart, their tangents along it.
    inner = (s.centres[:, 0] > 1.5) & (s.centres[:, 0] < 10.5)
    assert np.abs(s.centres[inner, 1:]).max() < 0.05
    np.testing.assert_allclose(np.linalg.norm(np.diff(s.centres[inner], axis=0), axis=1), 0.5, atol=0.01)
    assert np.abs(s.tangents[inner, 0]).min() > 0.99
    valid = s.valid & (s.s_m > 1.5) & (s.s_m < s.s_m.max() - 1.5)
    assert valid.sum() >= 5
    for img in s.images[valid]:
        # Every point lies at r = 1 m: bin 10 of 20 over 2 m holds the mass ...
        radial = img.sum(axis=1)
        assert radial[9:11].sum() > 0.95 * radial.sum()
        # ... spread evenly around the axis.
        angular = img.sum(axis=0)
        assert angular.min() > 0.5 * angular.mean()
    # Without normalisation, each image holds its box's points.
    np.testing.assert_allclose(s.images[valid].sum(axis=(1, 2)), s.point_count[valid], rtol=1e-4)


def true_centerline_in_sensor(run, i):
    line = run.centerlines[0]["points"]
    T = np.linalg.inv(run.poses[i])
    return line @ T[:3, :3].T + T[:3, 3]


def nearest_distance(points, polyline, step=0.01):
    """Distance from each point to a densely resampled polyline (numpy, brute force)."""
    seg = np.diff(polyline, axis=0)
    dense = [polyline[:1]]
    for p, d in zip(polyline[:-1], seg):
        k = max(1, int(np.ceil(np.linalg.norm(d) / step)))
        dense.append(p + np.outer(np.arange(1, k + 1) / k, d))
    dense = np.concatenate(dense)
    return np.array([np.min(np.linalg.norm(dense - p, axis=1)) for p in points])


def test_simulated_scan_axis_against_the_true_centreline(tunnel_run):
    truth = true_centerline_in_sensor(tunnel_run, 0)
    r = slidemap.detect_axis(tunnel_run.scans[0], "slices")
    assert r.ok, r.message
    d = slidemap.axis_distance(r, truth)
    assert d["compared"] > 0.8 * len(r.curve)
    assert d["mean_m"] < 0.10
    # The library's distance agrees with a brute-force one.
    brute = nearest_distance(r.curve, truth)
    inside = brute < 1.0
    assert abs(np.mean(brute[inside]) - d["mean_m"]) < 0.01
    s, dist = r.project(r.curve)
    np.testing.assert_allclose(dist, 0, atol=1e-9)
    np.testing.assert_allclose(s, r.arc_length, atol=1e-6)
