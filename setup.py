"""The compiled parts of mavkin.

Cython pure-Python-mode modules, one file that runs as Python and compiles to C as a
module of its own beside it (``scalar.py`` -> ``_scalar``): the per-sample conversions
(kinematics/scalar.py), the gyro-only propagators (kinematics/propagators.py), the
accelerometer-bias Kalman arithmetic (kinematics/accelbias_kf.py), the dead reckoning
(kinematics/navigation.py) and the error-state filter's kernel (kinematics/eskf.py). C:
the framer's one-whole-frame path (service/mavlink/_framing.c) and the deferred
statistics' gathering buffer (service/vehicle/_rows.c).

Everything else is in pyproject.toml. The extensions are optional: where no C compiler is
found, pip installs mavkin without them and the Python references run instead (the
``COMPILED`` of ``mavkin.kinematics.propagators``, ``.eskf``,
``.navigation`` and ``.scalar``, of ``mavkin.mavlink.framing``, of ``mavkin.vehicle.rows``
and of ``mavkin.transport.udp``, say which).
"""

from setuptools import Extension, setup

# one source, two modules: the .py as it is, and the same file compiled under the name
# of the module that the .py binds in place of its own functions where it was built
CYTHON = {
    "mavkin.kinematics._scalar": "kinematics/scalar.py",
    "mavkin.kinematics._propagators": "kinematics/propagators.py",
    "mavkin.kinematics._accelbias": "kinematics/accelbias_kf.py",
    "mavkin.kinematics._navigation": "kinematics/navigation.py",
    "mavkin.kinematics._eskf": "kinematics/eskf.py",
}


def cython_extensions() -> list[Extension]:
    try:
        from Cython.Build import cythonize
    except ImportError:  # no Cython in the build: the .py files run as they are
        return []
    exts = [
        # no fused multiply-add: compiled, a kernel rounds where its Python rounds
        Extension(name, [src], extra_compile_args=["-O2", "-ffp-contract=off"], optional=True)
        for name, src in CYTHON.items()
    ]
    return cythonize(
        exts, build_dir="build/cython", language_level=3, quiet=True,
        compiler_directives={"binding": False, "embedsignature": True},
    )  # fmt: skip


setup(
    ext_modules=cython_extensions()
    + [
        Extension(
            "mavkin.mavlink._framing",
            ["service/mavlink/_framing.c"],
            extra_compile_args=["-O2"],
            optional=True,
        ),
        Extension(
            "mavkin.vehicle._rows",
            ["service/vehicle/_rows.c"],
            extra_compile_args=["-O2"],
            optional=True,
        ),
    ]
)
