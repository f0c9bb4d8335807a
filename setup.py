"""The one compiled part of mavkin: the gyro-only propagators (kinematics/_propagators.c).

Everything else is in pyproject.toml. The extension is optional: where no C compiler is
found, pip installs mavkin without it and the Python reference runs instead
(``mavkin.kinematics.propagators.COMPILED`` says which).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "mavkin.kinematics._propagators",
            ["kinematics/_propagators.c"],
            # no fused multiply-add: the C must round where the Python reference rounds
            extra_compile_args=["-O2", "-ffp-contract=off"],
            optional=True,
        )
    ]
)
