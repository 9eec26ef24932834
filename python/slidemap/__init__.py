# SPDX-License-Identifier: GPL-3.0-or-later
"""slidemap: tunnel mapping from 3D laser scans by slide image registration, from Python.

The functions take clouds (`Cloud`, an (N, 3) array, or a file path) and keyword settings that mirror
the C++ Config structs field by field: `register(a, b, min_fit=0.5, fusion={"icp": {"max_iterations":
10}})`. Nested settings are dicts, dotted keys (`**{"fusion.icp.max_iterations": 10}`) or keys joined
by double underscores (`fusion__icp__max_iterations=10`). The Config classes themselves (`PairConfig`,
`SlideImageConfig`, ...) are the C++ structs: same names, same defaults, the header comments as
docstrings; pass one as `config=` to start from it. An unknown key or a value of the wrong type raises
ValueError naming the key and the nearest valid ones; the library's own errors raise `slidemap.Error`
(a ValueError) with the C++ message and its `subject` (a file path or a setting). See docs/python.md.
"""
import copy as _copy
import difflib as _difflib
import os as _os

import numpy as _np

from . import _slidemap as _core
from ._slidemap import *  # noqa: F401,F403  (the Config classes, enums, Cloud, AxisResult, Error)
from ._slidemap import Cloud, Error

__version__ = _core.__version__

# ---------------------------------------------------------------------------------------------------
# Config objects: keyword settings, their checks, repr and dict form.


def _is_config(obj):
    return hasattr(type(obj), "_fields")


def _is_enum(obj):
    return hasattr(type(obj), "__members__") and not _is_config(obj)


def _leaf_paths(obj, prefix=""):
    for name in type(obj)._fields:
        value = getattr(obj, name)
        if _is_config(value):
            yield from _leaf_paths(value, prefix + name + ".")
        else:
            yield prefix + name


def _unknown_key(obj, path, key, root):
    fields = type(obj)._fields
    near = [path + k for k in _difflib.get_close_matches(key, fields, n=3, cutoff=0.6)]
    # The same name deeper in the tree (register(..., box_spacing_m=...) means fusion.slide.images.box_spacing_m).
    leaves = list(_leaf_paths(root))
    near += [p for p in leaves if p.rsplit(".", 1)[-1] == key and p not in near]
    if not near:
        near = _difflib.get_close_matches(path + key, leaves, n=3, cutoff=0.6)
    msg = f"unknown setting '{path}{key}' for {type(root).__name__}"
    if near:
        msg += "; did you mean " + " or ".join(f"'{n}'" for n in near[:4]) + "?"
    msg += f" (valid keys{' under ' + path.rstrip('.') if path else ''}: {', '.join(fields)})"
    return ValueError(msg)


def _enum_value(enum_type, value, key):
    if isinstance(value, enum_type):
        return value
    if isinstance(value, str):
        wanted = value.lower().replace("_", "").replace("-", "")
        for name, member in enum_type.__members__.items():
            if name.lower().replace("_", "") == wanted:
                return member
    names = ", ".join(enum_type.__members__)
    raise ValueError(f"setting '{key}': expected one of {names} (a {enum_type.__name__}), got {value!r}")


def _set(obj, name, value, key):
    current = getattr(obj, name)
    if _is_config(current) and not isinstance(value, type(current)):
        raise ValueError(f"setting '{key}': expected a dict or a {type(current).__name__}, got {value!r}")
    if _is_enum(current):
        value = _enum_value(type(current), value, key)
    elif isinstance(current, bool) and not isinstance(value, (bool, _np.bool_)):
        raise ValueError(f"setting '{key}': expected True or False, got {value!r}")
    elif isinstance(current, (int, float)) and not isinstance(current, bool) and isinstance(value, (bool, str)):
        raise ValueError(f"setting '{key}': expected a number, got {value!r}")
    if isinstance(value, (float, _np.floating)) and not _np.isfinite(value) or (
            isinstance(current, _np.ndarray) and not _np.all(_np.isfinite(_np.asarray(value, dtype=float)))):
        raise ValueError(f"setting '{key}': expected a finite number, got {value!r}")
    try:
        setattr(obj, name, value)
    except TypeError:
        expected = type(current).__name__ if current is not None else "a value of the field's type"
        if isinstance(current, _np.ndarray):
            expected = f"an array of shape {current.shape}"
        raise ValueError(f"setting '{key}': expected {expected}, got {value!r}") from None


def apply_settings(config, settings, _path="", _root=None):
    """Applies keyword settings to a Config object in place and returns it.

    Keys are field names; a nested Config takes a dict (or a Config of its type); dotted keys and
    double underscores reach into nested Configs. Enums take their member or its name as a string
    (case and underscores ignored: "point_to_plane" for IcpMethod.PointToPlane). Raises ValueError
    for an unknown key (naming the nearest valid keys) or a value of the wrong type.
    """
    root = config if _root is None else _root
    for raw_key, value in settings.items():
        key = raw_key.replace("__", ".")
        head, _, rest = key.partition(".")
        if head not in type(config)._fields:
            raise _unknown_key(config, _path, head, root)
        full = _path + head
        if rest:
            child = getattr(config, head)
            if not _is_config(child):
                raise ValueError(f"setting '{full}' is a value, not a group: '{_path}{key}' does not exist")
            apply_settings(child, {rest: value}, full + ".", root)
        elif isinstance(value, dict) and _is_config(getattr(config, head)):
            apply_settings(getattr(config, head), value, full + ".", root)
        else:
            _set(config, head, value, full)
    return config


def _make_config(cls, config, settings):
    if config is None:
        cfg = cls()
    elif isinstance(config, cls):
        cfg = _copy.copy(config)
    elif isinstance(config, dict):
        cfg = apply_settings(cls(), config)
    else:
        raise ValueError(f"config: expected a {cls.__name__} or a dict, got {type(config).__name__}")
    return apply_settings(cfg, settings)


def config_to_dict(config):
    """A Config object as nested dicts of plain values (enums by name, arrays as lists)."""
    out = {}
    for name in type(config)._fields:
        v = getattr(config, name)
        if _is_config(v):
            v = config_to_dict(v)
        elif _is_enum(v):
            v = v.name
        elif isinstance(v, _np.ndarray):
            v = v.tolist()
        out[name] = v
    return out


def _config_repr(self):
    parts = []
    for name in type(self)._fields:
        v = getattr(self, name)
        if isinstance(v, _np.ndarray):
            v = v.tolist()
        parts.append(f"{name}={v!r}" if not _is_enum(v) else f"{name}={type(v).__name__}.{v.name}")
    return f"{type(self).__name__}({', '.join(parts)})"


def _config_eq(self, other):
    return type(self) is type(other) and config_to_dict(self) == config_to_dict(other)


CONFIG_TYPES = []
for _name in dir(_core):
    _cls = getattr(_core, _name)
    if isinstance(_cls, type) and hasattr(_cls, "_fields"):
        _cls.__repr__ = _config_repr
        _cls.__eq__ = _config_eq
        _cls.__hash__ = None
        _cls.to_dict = config_to_dict
        CONFIG_TYPES.append(_cls)


class Result(dict):
    """A result: a dict whose keys are also attributes (`r.transform`, `r["transform"]`)."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(f"{type(self).__name__} has no '{name}' (keys: {', '.join(self)})") from None

    def __dir__(self):
        return list(self) + list(super().__dir__())

    def __repr__(self):
        inner = ", ".join(f"{k}={_short(v)}" for k, v in self.items())
        return f"{type(self).__name__}({inner})"


def _short(v):
    if isinstance(v, _np.ndarray):
        return f"array{v.shape}"
    if isinstance(v, (list, tuple)) and (len(v) > 3 or any(isinstance(x, (dict, list, _np.ndarray)) for x in v)):
        return f"[{len(v)} items]"
    if isinstance(v, dict):
        return "{...}"
    return repr(v)


# ---------------------------------------------------------------------------------------------------
# Clouds


def _cloud(x, what="cloud"):
    if isinstance(x, Cloud):
        return x
    if isinstance(x, (str, bytes, _os.PathLike)):
        return read_cloud(x)
    if isinstance(x, dict) and "points" in x:
        return Cloud(x["points"], x.get("intensity"))
    return Cloud(_np.asarray(x))


def read_cloud(path):
    """Reads a point cloud file (PCD, PLY, XYZ/TXT/CSV, 3DTK .3d; docs/formats.md) into a `Cloud`.

    `cloud.points` is an (N, 3) float32 array and `cloud.fields` the other per-point fields by name,
    both views of the loaded data (no copy). `cloud.info` says what the reader learned about the file
    (format, encoding, fields, organized size, NaN/inf points dropped). Raises slidemap.Error with the
    file name on any bad input.
    """
    return _core._read_cloud(_os.fspath(path))


def write_cloud(path, cloud, intensity=None, **options):
    """Writes a cloud as PCD or PLY (by extension), atomically.

    `cloud` is a Cloud or an (N, 3) array (then `intensity` may give an (N,) array). Options are the
    fields of `WriteOptions`: pcd_encoding ("ascii", "binary", "binary_compressed"), ply_encoding
    ("ascii", "binary_little_endian", "binary_big_endian").
    """
    if not isinstance(cloud, Cloud):
        cloud = Cloud(_np.asarray(cloud), intensity)
    elif intensity is not None:
        raise ValueError("intensity: give it with an array of points, not with a Cloud (set cloud.intensity instead)")
    _core._write_cloud(_os.fspath(path), cloud, _make_config(WriteOptions, None, options))


# ---------------------------------------------------------------------------------------------------
# Axis and slide images


def detect_axis(points, method="slices", config=None, **settings):
    """The natural axis of a scan (axis/detect_axis.hpp) by detector `method` (see `axis_methods`).

    Settings are the fields of that detector's Config (e.g. SlicesAxisConfig: slice_spacing_m, ...;
    `assess` holds the shared ones: gravity, voxel_m, detect_branches, ...). Returns an AxisResult:
    status, curve (M, 3), tangents, confidence, arc_length, branches, side_branch (one per point).
    """
    if method not in axis_methods:
        near = _difflib.get_close_matches(str(method), axis_methods, n=2)
        raise ValueError(f"unknown axis method {method!r}" + (f"; did you mean {' or '.join(near)}?" if near else "")
                         + f" (valid: {', '.join(axis_methods)})")
    axis_config = AxisConfig()
    sub_type = type(getattr(axis_config, method))
    setattr(axis_config, method, _make_config(sub_type, config, settings))
    return _core._detect_axis(_cloud(points), method, axis_config)


def slide_images(points, axis, config=None, **settings):
    """The slide images of a scan along its axis (registration/slide_image.hpp, thesis Algorithm 3).

    `axis` is the AxisResult of detect_axis on the same points. Settings are the fields of
    SlideImageConfig (box_spacing_m, rot_bins, rad_bins, max_radius_m, blur, ...). Returns a Result:
    images (boxes x r x theta, float32; row r covers [r, r+1) x max_radius_m / rad_bins, column t the
    angle [t, t+1) x 2 pi / rot_bins from the gravity reference), s_m (each box's arc length on the
    axis), centres, tangents and gravity_refs ((B, 3): each box's frame), valid, point_count,
    intensity (when intensity_channel), axis_curve (the axis the boxes were cut along, extended), and
    the bins and sizes used.
    """
    cfg = _make_config(SlideImageConfig, config, settings)
    if not isinstance(axis, AxisResult):
        raise ValueError("axis: expected the AxisResult of detect_axis")
    return Result(_core._slide_images(_cloud(points), axis, cfg))


# ---------------------------------------------------------------------------------------------------
# Registration


def register(base, new, method="fusion", init=None, config=None, **settings):
    """Registers scan `new` to scan `base` (registration/register_pair.hpp): T_base_new.

    `method` is one of `pair_methods` (icp, slide, fusion, fusion-ndt); `init` an optional 4x4 initial
    guess (ICP starts from it; fusion verifies it beside its other hypotheses). Settings are the fields
    of PairConfig (axis_method, gravity, min_fit, max_free_space, thin, fusion={...}, axis={...}).
    Returns a Result with: transform (4x4), status ("ok", "ambiguous", ...), registered, message,
    hypotheses (every verified one: source, transform, fit, free_space, score, chosen, runner_up),
    trials (every one tried, failed ones included), time_ms (per stage), verification_quality,
    free_space, slide, refine, degeneracy, base_axis and new_axis.
    """
    if method not in pair_methods:
        near = _difflib.get_close_matches(str(method), pair_methods, n=2)
        raise ValueError(f"unknown registration method {method!r}" + (f"; did you mean {' or '.join(near)}?" if near else "")
                         + f" (valid: {', '.join(pair_methods)})")
    cfg = _make_config(PairConfig, config, settings)
    init_m = None if init is None else _np.asarray(init, dtype=float)
    return Result(_core._register(_cloud(base, "base"), _cloud(new, "new"), method, init_m, cfg))


# ---------------------------------------------------------------------------------------------------
# Simulation

_WORLD_CONFIGS = {"tunnel": "TunnelConfig", "hall": "HallConfig", "mine": "MineConfig", "survey": "SurveyConfig"}


def simulate(world="tunnel", seed=1, world_config=None, survey=None, config=None, **settings):
    """Simulates a scan sequence through a world (simulation/), in memory, as `slidemap simulate` does.

    `world` is tunnel, hall, mine or survey (then `survey` is the map: a Cloud, an array or a path).
    `seed` seeds the world's layout and the run. `world_config` holds the world's settings (a dict or
    a TunnelConfig / HallConfig / MineConfig / SurveyConfig). Settings are the fields of SequenceConfig:
    path={"scans": 5, "spacing_m": 2.5, ...}, scanner={...}, voxel_size_m, raw. As on the command
    line, the tunnel's run goes up and back and the hall and survey are scanned by the omni scanner
    unless the settings say otherwise.
    Returns a Result: scans (list of Cloud, sensor frame), poses ((n, 4, 4) T_world_sensor),
    centerlines (world frame; [0] is the main passage), drive_path, scan_stats, seconds.
    """
    if world not in _WORLD_CONFIGS:
        near = _difflib.get_close_matches(str(world), list(_WORLD_CONFIGS), n=2)
        raise ValueError(f"unknown world {world!r}" + (f"; did you mean {' or '.join(near)}?" if near else "")
                         + f" (valid: {', '.join(_WORLD_CONFIGS)})")
    base = SequenceConfig() if config is None else _copy.copy(config)
    if config is None:
        base.path.up_and_back = world == "tunnel"
        base.scanner.type = ScannerType.Omni if world in ("hall", "survey") else ScannerType.Nod
    _set(base, "seed", seed, "seed")
    seq = apply_settings(base, settings)
    wcls = getattr(_core, _WORLD_CONFIGS[world])
    wc = wcls()
    if hasattr(wc, "seed"):
        _set(wc, "seed", seed, "seed")
    if isinstance(world_config, wcls):
        wc = _copy.copy(world_config)
    elif world_config is not None:
        if not isinstance(world_config, dict):
            raise ValueError(f"world_config: expected a dict or a {wcls.__name__}")
        apply_settings(wc, world_config)
    survey_cloud = None if survey is None else _cloud(survey, "survey")
    return Result(_core._simulate(world, seq, wc, survey_cloud))


# ---------------------------------------------------------------------------------------------------
# Mapping


def _plain(value):
    """A bound result struct as a dict (recursively); lists of 4x4 transforms as one (n, 4, 4) array."""
    if _is_config(value):
        return {name: _plain(getattr(value, name)) for name in type(value)._fields}
    if isinstance(value, list):
        if value and all(isinstance(v, _np.ndarray) and v.shape == (4, 4) for v in value):
            return _np.array(value)
        return [_plain(v) for v in value]
    return value


def map(scans, config=None, map_voxel_m=0.05, progress=None, **settings):  # noqa: A001 (slidemap.map)
    """Maps a whole scan sequence (mapping/mapper.hpp), as `slidemap map` does, in memory.

    `scans` is a folder of scan files (sorted naturally; docs/formats.md says which files are scans), a
    list file (.lst), or a list of Clouds, (N, 3) arrays or file paths, in mapping order. Settings are
    the fields of MapConfig (method, last_k, loop_closure, pair={...}, graph={...}, ...).
    `map_voxel_m` is the merged map's voxel grid (m; `slidemap map --map-voxel`'s default);
    `progress(stage, done, total)` is called as the work advances.
    Returns a Result: poses ((n, 4, 4) T_world_scan, final: MapResult's T_world), odometry_poses
    (T_world_odometry, before the pose graph),
    edges (one dict per registration, as MapResult's EdgeRecord), scan_status, map (the merged Cloud),
    map_scan (each map point's scan index), map_colour ((K, 3) uint8, a colour per scan), files (the
    scan files, when read from disk), and the other fields of MapResult (graph, seconds, ...).
    """
    cfg = _make_config(MapConfig, config, settings)
    if isinstance(scans, (str, bytes, _os.PathLike)):
        arg = _os.fspath(scans)
    else:
        arg = [_os.fspath(s) if isinstance(s, (str, _os.PathLike)) else _cloud(s) for s in scans]
        if not arg:
            raise ValueError("scans: the list is empty")
    result, cloud, scan_of, colour, files = _core._map(arg, cfg, float(map_voxel_m), progress)
    out = _plain(result)
    out["poses"] = _np.array(result.T_world).reshape(-1, 4, 4)
    out["odometry_poses"] = _np.array(result.T_world_odometry).reshape(-1, 4, 4)
    out.update(map=cloud, map_scan=scan_of, map_colour=colour, files=files)
    return Result(out)


# `from slidemap import *` leaves the builtin map alone: the mapper is slidemap.map.
__all__ = [n for n in dir() if not n.startswith("_") and n != "map"]
