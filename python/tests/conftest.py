# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared fixtures: the command-line binary (the C++ side of the round trips) and a short simulated run."""
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

import slidemap


def _find_exe():
    exe = os.environ.get("SLIDEMAP_EXE")
    if exe and os.path.exists(exe):
        return exe
    return shutil.which("slidemap")


@pytest.fixture(scope="session")
def exe():
    path = _find_exe()
    if not path:
        pytest.skip("the slidemap binary is needed (set SLIDEMAP_EXE; ctest does)")
    return path


@pytest.fixture(scope="session")
def info(exe):
    """`slidemap info FILE --json` as a dict."""
    def run(path):
        out = subprocess.run([exe, "info", str(path), "--json"], check=True, capture_output=True, text=True).stdout
        j = json.loads(out)
        return j[0] if isinstance(j, list) else j
    return run


@pytest.fixture(scope="session")
def tunnel_run():
    """Four stops of the simulated tunnel (seed 1), 2.5 m apart, driven one way."""
    return slidemap.simulate("tunnel", seed=1, path={"scans": 4, "up_and_back": False})


def relative_pose(poses, i, j):
    """T_i_j from T_world_i and T_world_j."""
    return np.linalg.inv(poses[i]) @ poses[j]


def pose_error(T_a, T_b):
    """Translation (m) and rotation (rad) of T_a^-1 T_b."""
    D = np.linalg.inv(T_a) @ T_b
    angle = np.arccos(np.clip((np.trace(D[:3, :3]) - 1) / 2, -1.0, 1.0))
    return float(np.linalg.norm(D[:3, 3])), float(angle)


def read_pcd_numpy(path):
    """An independent PCD reader (ascii and binary, F4 fields only): header and data by numpy."""
    with open(path, "rb") as f:
        header = {}
        while True:
            line = f.readline().decode().strip()
            if not line or line.startswith("#"):
                continue
            key, _, value = line.partition(" ")
            header[key] = value.split()
            if key == "DATA":
                break
        fields, n = header["FIELDS"], int(header["POINTS"][0])
        assert header["TYPE"] == ["F"] * len(fields) and header["SIZE"] == ["4"] * len(fields)
        if header["DATA"][0] == "binary":
            data = np.frombuffer(f.read(n * 4 * len(fields)), dtype="<f4").reshape(n, len(fields))
        else:
            data = np.loadtxt(f, dtype=np.float32, ndmin=2)
    return {name: data[:, k] for k, name in enumerate(fields)}
