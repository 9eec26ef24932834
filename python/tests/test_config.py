# SPDX-License-Identifier: GPL-3.0-or-later
"""The Config objects mirror the C++ structs; keyword settings are checked, and wrong ones raise ValueError."""
import os
import re

import numpy as np
import pytest

import slidemap

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")


def header_fields(header, struct):
    """Field names and `///<` comments of a struct, read from its header with a plain regex."""
    text = open(os.path.join(ROOT, header)).read()
    body = re.search(r"struct " + struct + r" \{(.*?)\n\};", text, re.S).group(1)
    fields = {}
    for m in re.finditer(r"^\s+[\w:<>]+\s+(\w+)(?: = [^;]*)?;\s*(?:///<\s*(.*))?$", body, re.M):
        fields[m.group(1)] = (m.group(2) or "").strip()
    return fields


@pytest.mark.parametrize("header,struct", [
    ("registration/slide_image.hpp", "SlideImageConfig"),
    ("registration/icp.hpp", "IcpConfig"),
    ("simulation/scanner.hpp", "NoiseConfig"),
])
def test_fields_and_docstrings_come_from_the_header(header, struct):
    cls = getattr(slidemap, struct)
    expected = header_fields(header, struct)
    assert expected, "the regex found no field"
    for name, comment in expected.items():
        assert name in cls._fields
        if comment:
            assert comment in getattr(cls, name).__doc__


def test_defaults_are_the_headers():
    # A few defaults read straight from the header text (the values are the C++ objects' own).
    text = open(os.path.join(ROOT, "registration/slide_image.hpp")).read()
    for name in ("box_spacing_m", "rot_bins", "rad_bins", "blur_max_m"):
        value = float(re.search(name + r" = ([0-9.]+);", text).group(1))
        assert getattr(slidemap.SlideImageConfig(), name) == value


def test_nested_settings_reach_the_struct():
    c = slidemap.apply_settings(slidemap.PairConfig(), {
        "min_fit": 0.25,
        "fusion": {"icp": {"max_iterations": 7}, "overlap": "axis_range"},
        "fusion.slide.images.rot_bins": 36,
        "fusion__slide__compare__metric": "chi_square",
        "axis_method": "hough",
        "gravity": [0, 0, -2],
    })
    assert c.min_fit == 0.25
    assert c.fusion.icp.max_iterations == 7
    assert c.fusion.overlap == slidemap.OverlapMode.AxisRange
    assert c.fusion.slide.images.rot_bins == 36
    assert c.fusion.slide.compare.metric == slidemap.SlideMetric.ChiSquare
    assert c.axis_method == slidemap.AxisMethod.hough
    np.testing.assert_array_equal(c.gravity, [0, 0, -2])
    # Other values keep their defaults.
    assert c.fusion.icp.trim_fraction == slidemap.FusionConfig().icp.trim_fraction
    d = c.to_dict()
    assert d["fusion"]["icp"]["max_iterations"] == 7 and d["axis_method"] == "hough"


def test_unknown_keys_name_the_nearest():
    pts = np.zeros((10, 3))
    with pytest.raises(ValueError, match=r"unknown setting 'min_fitt'.*'min_fit'"):
        slidemap.register(pts, pts, min_fitt=0.5)
    # A field of a nested struct given at the top: the message names its full path.
    with pytest.raises(ValueError, match=r"'fusion\.slide\.images\.box_spacing_m'"):
        slidemap.register(pts, pts, box_spacing_m=0.2)
    with pytest.raises(ValueError, match=r"unknown setting 'fusion\.icp\.max_iteration'.*'fusion\.icp\.max_iterations'"):
        slidemap.register(pts, pts, fusion={"icp": {"max_iteration": 3}})
    with pytest.raises(ValueError, match="slice_spacing"):
        slidemap.detect_axis(pts, "slices", slice_spacing=0.3)
    with pytest.raises(ValueError, match="did you mean"):
        slidemap.simulate("tunnel", path={"scan": 3})
    with pytest.raises(ValueError, match="unknown axis method 'slice'.*slices"):
        slidemap.detect_axis(pts, "slice")
    with pytest.raises(ValueError, match="fusion-ndt"):
        slidemap.register(pts, pts, method="ndt")


def test_wrong_values_raise_value_error():
    pts = np.zeros((10, 3))
    with pytest.raises(ValueError, match="fusion.icp.max_iterations"):
        slidemap.register(pts, pts, fusion={"icp": {"max_iterations": 2.5}})
    with pytest.raises(ValueError, match="thin"):
        slidemap.register(pts, pts, thin="yes")
    with pytest.raises(ValueError, match="expected one of None, PerPoint, PerImage, Matched"):
        slidemap.slide_images(pts, None, blur="gaussian")
    with pytest.raises(ValueError, match="gravity"):
        slidemap.register(pts, pts, gravity=[0, 1])
    with pytest.raises(ValueError, match="'fusion'.*dict"):
        slidemap.register(pts, pts, fusion=3)
    with pytest.raises(ValueError, match="min_fit.*finite"):
        slidemap.register(pts, pts, min_fit=float("nan"))
    with pytest.raises(ValueError, match="gravity.*finite"):
        slidemap.register(pts, pts, gravity=[0, 0, float("inf")])
    with pytest.raises(ValueError, match="seed"):
        slidemap.simulate("tunnel", seed=-1)


def test_values_the_library_rejects_raise_its_error(tunnel_run):
    scan = tunnel_run.scans[0]
    # The C++ detector validates its config and throws slidemap::Error: a ValueError here.
    with pytest.raises(slidemap.Error) as e:
        slidemap.detect_axis(scan, "slices", slice_spacing_m=-1.0)
    assert isinstance(e.value, ValueError) and str(e.value)
    axis = slidemap.detect_axis(scan, "slices")
    with pytest.raises(ValueError):
        slidemap.slide_images(scan, axis, rot_bins=0)


def test_config_objects_copy_and_compare():
    import copy
    a = slidemap.PairConfig()
    b = copy.deepcopy(a)
    assert a == b
    b.fusion.icp.max_iterations += 1
    assert a != b and a.fusion.icp.max_iterations == slidemap.PairConfig().fusion.icp.max_iterations
    assert "PairConfig(" in repr(a)
    # Passing a config object does not change it.
    cfg = slidemap.SlicesAxisConfig()
    r = slidemap.detect_axis(np.zeros((3, 3)), "slices", config=cfg, max_iterations=3)
    assert r.status == "too_few_points" and not r.ok
    assert cfg.max_iterations == slidemap.SlicesAxisConfig().max_iterations
