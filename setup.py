"""Builds quad_mj's two C libraries: the rotor plugin (quad_mj/sim/rotor/rotor.c), against the pinned
MuJoCo's headers, and the env kernels (quad_mj/sim/kernels/: Action2RPM and the per-period
bookkeeping), which need no MuJoCo.

It also puts the configs (``experiments/``) and the MJCF template (``assets/mjcf/``), which the
repository keeps at its top level, into the built package as ``quad_mj/data/`` (:class:`BuildPy`),
so that an installed wheel trains anywhere; a source checkout reads them in place.

Everything else about the package is in pyproject.toml. The plugin is a plain shared library
(loaded by quad_mj.sim.rotor through ctypes, not imported as a Python module); it links against the
libmujoco of the build environment's mujoco-core wheel and, at run time, binds to the libmujoco
that ``import mujoco`` has already loaded (same soname).
"""

import importlib.util
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

DATA = {"experiments": "experiments", "assets/mjcf": "mjcf"}
"""Top-level folder of the repository -> its place under quad_mj/data/ in a built package."""


def mujoco_dir() -> Path:
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("building quad_mj needs the mujoco-core wheel in the build environment "
                           "(pyproject.toml [build-system] requires it)")
    return Path(list(spec.submodule_search_locations)[0])


class BuildNative(build_ext):
    def build_extension(self, ext):
        if ext.name != ROTOR:
            return super().build_extension(ext)
        root = mujoco_dir()
        libraries = sorted(root.glob("libmujoco.so*")) + sorted(root.glob("libmujoco*.dylib"))
        if not (root / "include" / "mujoco" / "mujoco.h").is_file() or not libraries:
            raise RuntimeError(f"no MuJoCo headers or library under {root}")
        ext.include_dirs.append(str(root / "include"))
        ext.extra_link_args.append(str(libraries[0]))
        super().build_extension(ext)

    def get_export_symbols(self, ext):
        return EXPORTS[ext.name]   # plain C libraries, loaded with ctypes: no PyInit_


class BuildPy(build_py):
    """The package's modules, and the repository's configs and MJCF under ``quad_mj/data/``."""

    def run(self):
        super().run()
        root = Path(__file__).resolve().parent
        for source, target in DATA.items():
            for path in sorted((root / source).rglob("*")):
                if path.is_file() and path.suffix in (".yaml", ".xml", ".sh") and "__pycache__" not in path.parts:
                    dest = Path(self.build_lib) / "quad_mj" / "data" / target / path.relative_to(root / source)
                    self.mkpath(str(dest.parent))
                    self.copy_file(str(path), str(dest))


ROTOR, KERNELS = "quad_mj.sim.rotor._rotor", "quad_mj.sim.kernels._kernels"
EXPORTS = {ROTOR: ["quad_mj_rotor_abi", "quad_mj_rotor_register", "quad_mj_rotor_last_error"],
           KERNELS: ["quad_mj_mix", "quad_mj_periods"]}

setup(
    ext_modules=[Extension(ROTOR, sources=["quad_mj/sim/rotor/rotor.c"], extra_compile_args=["-O2"]),
                 Extension(KERNELS, sources=["quad_mj/sim/kernels/mixer.c", "quad_mj/sim/kernels/periods.c"],
                           extra_compile_args=["-O2"], libraries=["m"])],
    cmdclass={"build_ext": BuildNative, "build_py": BuildPy},
)
