# SPDX-License-Identifier: GPL-3.0-or-later
"""read_cloud / write_cloud against the C++ command line's reader and writer and against numpy."""
import os
import subprocess
import sys

import numpy as np
import pytest

import slidemap
from conftest import read_pcd_numpy


def random_cloud(n=1000, seed=3):
    rng = np.random.default_rng(seed)
    points = (rng.normal(size=(n, 3)) * [5.0, 2.0, 1.0]).astype(np.float32)
    intensity = rng.uniform(0, 1000, size=n).astype(np.float32)
    return points, intensity


@pytest.mark.parametrize("name,options", [
    ("a.pcd", {}),
    ("a.pcd", {"pcd_encoding": "ascii"}),
    ("a.pcd", {"pcd_encoding": "binary_compressed"}),
    ("a.ply", {}),
    ("a.ply", {"ply_encoding": "ascii"}),
    ("a.ply", {"ply_encoding": "binary_big_endian"}),
])
def test_written_file_is_read_by_the_cli(tmp_path, info, name, options):
    points, intensity = random_cloud()
    path = tmp_path / name
    slidemap.write_cloud(path, points, intensity=intensity, **options)
    j = info(path)
    assert j["points"] == len(points)
    assert j["has_intensity"]
    # The CLI's bounds (double of the stored floats) are the array's, exactly.
    np.testing.assert_array_equal(j["bbox"]["min"], points.min(axis=0).astype(np.float64))
    np.testing.assert_array_equal(j["bbox"]["max"], points.max(axis=0).astype(np.float64))
    # And the module reads back every value exactly (ASCII is written with round-trip precision).
    back = slidemap.read_cloud(path)
    np.testing.assert_array_equal(back.points, points)
    np.testing.assert_array_equal(back.intensity, intensity)
    assert back.info["format"] == name.split(".")[1]


def test_cli_written_file_matches_an_independent_reader(tmp_path, exe):
    points, intensity = random_cloud(500, seed=5)
    src = tmp_path / "src.ply"
    slidemap.write_cloud(src, points, intensity=intensity)
    out = tmp_path / "converted.pcd"
    subprocess.run([exe, "convert", str(src), str(out)], check=True, capture_output=True)
    ref = read_pcd_numpy(out)  # numpy's reading of the C++ writer's file
    np.testing.assert_array_equal(np.stack([ref["x"], ref["y"], ref["z"]], axis=1), points)
    np.testing.assert_array_equal(ref["intensity"], intensity)
    cloud = slidemap.read_cloud(out)
    np.testing.assert_array_equal(cloud.points, points)
    np.testing.assert_array_equal(cloud.fields["intensity"], intensity)


def test_numpy_written_ascii_pcd(tmp_path):
    points, _ = random_cloud(200, seed=7)
    path = tmp_path / "np.pcd"
    header = (f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {len(points)}\n"
              f"HEIGHT 1\nVIEWPOINT 1 2 3 1 0 0 0\nPOINTS {len(points)}\nDATA ascii\n")
    with open(path, "w") as f:
        f.write(header)
        np.savetxt(f, points, fmt="%.9g")
    cloud = slidemap.read_cloud(path)
    np.testing.assert_array_equal(cloud.points, points)
    assert cloud.intensity is None and cloud.fields == {}
    np.testing.assert_array_equal(cloud.sensor_origin, [1, 2, 3])
    assert cloud.info["fields"] == ["x", "y", "z"]


def test_points_are_views_of_the_cloud(tmp_path):
    points, _ = random_cloud(10)
    cloud = slidemap.Cloud(points)
    view = cloud.points
    assert view.dtype == np.float32 and view.shape == (10, 3)
    assert not np.shares_memory(view, points)  # the constructor copies ...
    view[0, 0] = 42.0                          # ... the property is the cloud's own storage
    assert cloud.points[0, 0] == 42.0
    assert np.shares_memory(cloud.points, view)
    slidemap.write_cloud(tmp_path / "v.pcd", cloud)
    assert slidemap.read_cloud(tmp_path / "v.pcd").points[0, 0] == 42.0
    read = slidemap.read_cloud(tmp_path / "v.pcd")
    assert np.shares_memory(read.points, read.points) and read.points.base is not None


def test_bad_files_raise_with_the_file_name(tmp_path):
    points, _ = random_cloud(100)
    good = tmp_path / "t.pcd"
    slidemap.write_cloud(good, points)
    data = good.read_bytes()
    bad = tmp_path / "truncated.pcd"
    bad.write_bytes(data[: len(data) - 100])
    with pytest.raises(slidemap.Error) as e:
        slidemap.read_cloud(bad)
    assert str(bad) in str(e.value) and e.value.subject == str(bad)
    assert isinstance(e.value, ValueError)
    missing = tmp_path / "missing.ply"
    with pytest.raises(slidemap.Error, match="missing.ply"):
        slidemap.read_cloud(missing)
    with pytest.raises(slidemap.Error, match="unknown.xyzw"):
        slidemap.write_cloud(tmp_path / "unknown.xyzw", points)


def test_invalid_arrays_are_rejected():
    with pytest.raises(slidemap.Error, match="shape"):
        slidemap.Cloud(np.zeros((5, 2)))
    pts = np.zeros((5, 3))
    pts[2, 1] = np.nan
    with pytest.raises(slidemap.Error, match="not finite"):
        slidemap.Cloud(pts)
    with pytest.raises(slidemap.Error, match="intensity"):
        slidemap.Cloud(np.zeros((5, 3)), intensity=np.zeros(4))
    with pytest.raises(ValueError, match="pcd_encoding"):
        slidemap.write_cloud("x.pcd", np.zeros((5, 3)), pcd_encoding="zip")


LAS_SAMPLES = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "datasets", "las-samples")
LASPY = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "tools", "laspy-2.5.4")


@pytest.fixture(scope="module")
def laspy():
    if not os.path.isdir(LAS_SAMPLES) or not os.path.isdir(LASPY):
        pytest.skip("needs ../shared/datasets/las-samples and ../shared/tools/laspy-2.5.4")
    sys.path.insert(0, LASPY)
    import laspy as module
    return module


def test_las_fields_against_laspy(laspy):
    path = os.path.join(LAS_SAMPLES, "extrabytes.las")
    cloud = slidemap.read_cloud(path)
    ref = laspy.read(path)
    assert len(cloud) == len(ref.points)
    # Positions are stored as float32 (the library's type): laspy's doubles rounded to float.
    xyz = np.stack([ref.x, ref.y, ref.z], axis=1)
    np.testing.assert_array_equal(cloud.points, xyz.astype(np.float32))
    np.testing.assert_array_equal(cloud.intensity, np.asarray(ref.intensity, dtype=np.float32))
    extra = list(ref.point_format.extra_dimension_names)
    assert extra and set(extra) <= set(cloud.fields)
    for name in extra:
        np.testing.assert_allclose(cloud.fields[name], np.asarray(ref[name], dtype=np.float64), rtol=1e-12)
    assert cloud.info["T_world_scan"] is None


def test_las_written_is_read_by_laspy(tmp_path, laspy):
    points, intensity = random_cloud(300, seed=11)
    path = tmp_path / "w.las"
    slidemap.write_cloud(path, points, intensity=intensity.round())
    ref = laspy.read(path)
    xyz = np.stack([ref.x, ref.y, ref.z], axis=1)
    np.testing.assert_allclose(xyz, points, atol=ref.header.scales.max())
    np.testing.assert_array_equal(np.asarray(ref.intensity, dtype=np.float32), intensity.round())
