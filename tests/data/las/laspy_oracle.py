#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
# The independent oracle of the LAS tests: laspy (../shared/tools/laspy-2.5.4, pure Python + numpy).
#   laspy_oracle.py dump FILE       -> JSON on stdout: version, point format, count, field names, and
#                                      per point x y z as float32 (what slidemap keeps), intensity, and
#                                      every extra-bytes dimension's values (scaled)
#   laspy_oracle.py write DIR       -> writes DIR/pf<N>.las for point formats 0-10 (random points, an
#                                      extra-bytes dimension in each), then dumps each as above into
#                                      DIR/pf<N>.json
import json
import sys

import laspy
import numpy as np


def dump(path):
    las = laspy.read(path)
    pf = las.point_format
    fields = [n.lower() if n in ("X", "Y", "Z") else n for n in pf.standard_dimension_names]
    extra = {}
    for d in pf.extra_dimensions:
        v = np.asarray(las[d.name], dtype=np.float64).reshape(len(las.points), -1)
        extra[d.name] = {"components": v.shape[1], "values": v.ravel().tolist()}
        fields.append(d.name)
    return {
        "version": str(las.header.version),
        "point_format": pf.id,
        "count": int(las.header.point_count),
        "fields": fields,
        "x": np.asarray(las.x, dtype=np.float32).tolist(),
        "y": np.asarray(las.y, dtype=np.float32).tolist(),
        "z": np.asarray(las.z, dtype=np.float32).tolist(),
        "x_double": np.asarray(las.x, dtype=np.float64).tolist(),
        "y_double": np.asarray(las.y, dtype=np.float64).tolist(),
        "z_double": np.asarray(las.z, dtype=np.float64).tolist(),
        "intensity": np.asarray(las.intensity, dtype=np.float64).tolist(),
        "extra": extra,
    }


def write(folder):
    rng = np.random.default_rng(7)
    for pf in range(11):
        version = "1.2" if pf <= 3 else "1.3" if pf <= 5 else "1.4"
        header = laspy.LasHeader(point_format=pf, version=version)
        header.scales = np.array([0.001, 0.002, 0.0005])
        header.offsets = np.array([1000.0, -250.0, 12.5])
        extra_type = ["f8", "u2", "i4", "f4", "u1", "i2", "u8", "f8", "i1", "u4", "f8"][pf]
        scaled = extra_type.startswith("i") or extra_type == "u2"
        header.add_extra_dims([laspy.ExtraBytesParams(name="range_m", type=extra_type, description="test",
                                                      scales=[0.01] if scaled else None, offsets=[5.0] if scaled else None)])
        las = laspy.LasData(header)
        n = 257 + pf
        las.x = 1000.0 + rng.uniform(-50, 50, n)
        las.y = -250.0 + rng.uniform(-50, 50, n)
        las.z = 12.5 + rng.uniform(-5, 5, n)
        las.intensity = rng.integers(0, 65536, n, dtype=np.uint16)
        if scaled:
            las["range_m"] = 5.0 + 0.01 * rng.integers(0 if extra_type[0] == "u" else -100, 100, n)
        else:
            info = np.iinfo(extra_type) if extra_type[0] == "u" else None
            las["range_m"] = rng.integers(0, min(info.max, 10**6), n) if info else rng.uniform(0, 80, n)
        path = f"{folder}/pf{pf}.las"
        las.write(path)
        with open(f"{folder}/pf{pf}.json", "w") as f:
            json.dump(dump(path), f)


if __name__ == "__main__":
    if sys.argv[1] == "dump":
        json.dump(dump(sys.argv[2]), sys.stdout)
    else:
        write(sys.argv[2])
