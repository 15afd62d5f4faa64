"""Builds the `aagc` wheel with libaagc inside it (`aagc/libaagc.so`, `.dylib` or `aagc.dll`).

The library comes from `$AAGC_LIB` (a path) if set, else from this checkout's
`target/release` (`cargo build --release -p aagc-ffi`); without either the build stops and
says so. The wheel is tagged `py3-none-<platform>`: the package is pure Python over ctypes, so
one wheel serves every Python 3 on that platform, but it carries a native library.

    cargo build --release -p aagc-ffi
    python -m pip wheel --no-deps -w dist bindings/python     # dist/aagc-0.1.0-py3-none-linux_x86_64.whl
    python -m pip install dist/aagc-*.whl
"""

import os
import shutil
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.dist import Distribution

try:  # setuptools >= 70.1 has bdist_wheel itself
    from setuptools.command.bdist_wheel import bdist_wheel
except ImportError:  # older: the `wheel` package's
    from wheel.bdist_wheel import bdist_wheel

HERE = Path(__file__).resolve().parent
NAMES = {"darwin": "libaagc.dylib", "win32": "aagc.dll"}
LIBNAME = NAMES.get(sys.platform, "libaagc.so")


def library():
    """The libaagc to bundle: `$AAGC_LIB`, else the checkout's release build."""
    env = os.environ.get("AAGC_LIB")
    path = Path(env) if env else HERE.parents[1] / "target" / "release" / LIBNAME
    if not path.is_file():
        how = "$AAGC_LIB" if env else "the checkout's release build"
        sys.exit(
            f"error: libaagc not found at {path} ({how}): run `cargo build --release -p "
            "aagc-ffi` in the repository, or set AAGC_LIB to the library's path"
        )
    return path


class BuildPyWithLibrary(build_py):
    """build_py, then libaagc copied into the package folder of the build."""

    def run(self):
        super().run()
        dst = Path(self.build_lib) / "aagc" / LIBNAME
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(library(), dst)


class Wheel(bdist_wheel):
    """A platform wheel (native library inside) for any Python 3."""

    def finalize_options(self):
        super().finalize_options()
        self.root_is_pure = False

    def get_tag(self):
        _, _, platform = super().get_tag()
        return "py3", "none", platform


class BinaryDistribution(Distribution):
    def has_ext_modules(self):
        return True


setup(
    cmdclass={"build_py": BuildPyWithLibrary, "bdist_wheel": Wheel},
    distclass=BinaryDistribution,
)
