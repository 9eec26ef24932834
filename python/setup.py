# SPDX-License-Identifier: GPL-3.0-or-later
"""pip install of the slidemap module, offline with Debian's setuptools and wheel:

    pip install --no-build-isolation ./python     (into a venv, or with --user / --target)

The extension is built by the project's CMake (the same build as `cmake --build`, target
slidemap_python) in a temporary folder, or in SLIDEMAP_CMAKE_BUILD_DIR when set (an existing build
folder is reused). SLIDEMAP_JOBS sets the build's parallelism (default 2).
"""
import glob
import os
import re
import shutil
import subprocess
import sys
import tempfile

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def version():
    text = open(os.path.join(ROOT, "CMakeLists.txt")).read()
    return re.search(r"project\(slidemap VERSION ([0-9.]+)", text).group(1)


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        build = os.environ.get("SLIDEMAP_CMAKE_BUILD_DIR") or os.path.join(os.path.abspath(self.build_temp), "cmake")
        if not os.path.exists(os.path.join(build, "CMakeCache.txt")):  # an existing build keeps its settings
            subprocess.run(["cmake", "-S", ROOT, "-B", build, "-DCMAKE_BUILD_TYPE=Release", "-DSLIDEMAP_BUILD_PYTHON=ON",
                            "-DSLIDEMAP_BUILD_TESTS=OFF", f"-DPython3_EXECUTABLE={sys.executable}"], check=True)
        subprocess.run(["cmake", "--build", build, "--target", "slidemap_python", "-j", os.environ.get("SLIDEMAP_JOBS", "2")],
                       check=True)
        built = glob.glob(os.path.join(build, "python", "slidemap", "_slidemap*.so"))
        if not built:
            raise RuntimeError(f"the build in {build} made no extension")
        target = self.get_ext_fullpath(ext.name)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        shutil.copy2(built[0], target)


# setuptools' work folders go to the temporary folder, not into the source tree.
WORK = os.path.join(tempfile.gettempdir(), "slidemap-setuptools")
os.makedirs(WORK, exist_ok=True)

setup(
    name="slidemap",
    options={"build": {"build_base": os.path.join(WORK, "build")}, "egg_info": {"egg_base": WORK}},
    version=version(),
    description="Tunnel mapping from 3D laser scans by slide image registration",
    license="GPL-3.0-or-later",
    packages=["slidemap"],
    ext_modules=[Extension("slidemap._slidemap", sources=[])],
    cmdclass={"build_ext": CMakeBuild},
    python_requires=">=3.9",
    install_requires=["numpy"],
    zip_safe=False,
)
