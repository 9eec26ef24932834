# SPDX-License-Identifier: GPL-3.0-or-later
"""`cmake --install` puts an importable package under the prefix."""
import os
import subprocess
import sys

import pytest


def test_cmake_install(tmp_path):
    build = os.environ.get("SLIDEMAP_BUILD_DIR")
    if not build:
        pytest.skip("needs SLIDEMAP_BUILD_DIR (ctest sets it)")
    subprocess.run(["cmake", "--install", build, "--component", "python", "--prefix", str(tmp_path)],
                   check=True, capture_output=True)
    found = [root for root, _, files in os.walk(tmp_path) if "__init__.py" in files and root.endswith("slidemap")]
    assert len(found) == 1
    env = dict(os.environ, PYTHONPATH=os.path.dirname(found[0]))
    out = subprocess.run([sys.executable, "-c", "import slidemap; print(slidemap.__file__); "
                          "print(slidemap.PairConfig().min_fit)"], env=env, capture_output=True, text=True, check=True,
                         cwd=tmp_path).stdout.split()
    assert out[0].startswith(str(tmp_path)) and float(out[1]) > 0


def test_pip_install_offline(tmp_path):
    build = os.environ.get("SLIDEMAP_BUILD_DIR")
    if not build:
        pytest.skip("needs SLIDEMAP_BUILD_DIR (ctest sets it)")
    # Checked in a child: importing setuptools here, after numpy's distutils, fails.
    if subprocess.run([sys.executable, "-c", "import pip, setuptools, wheel"], capture_output=True).returncode:
        pytest.skip("needs pip, setuptools and wheel (Debian: python3-pip, python3-setuptools, python3-wheel)")
    source = os.path.join(os.path.dirname(__file__), "..")
    env = dict(os.environ, SLIDEMAP_CMAKE_BUILD_DIR=build, PIP_DISABLE_PIP_VERSION_CHECK="1")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-build-isolation", "--no-deps", "--no-index",
                    "--target", str(tmp_path / "site"), source], check=True, capture_output=True, env=env)
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "site"))
    out = subprocess.run([sys.executable, "-c", "import slidemap; print(slidemap.__file__)"], env=env,
                         capture_output=True, text=True, check=True, cwd=tmp_path).stdout
    assert out.startswith(str(tmp_path / "site"))
