"""The compiled parts of mavkin: the gyro-only propagators (kinematics/_propagators.c),
the complementary filter's per-sample update (kinematics/_complementary.c) and its
accelerometer-bias Kalman arithmetic (kinematics/_accelbias.c), the dead reckoning
(kinematics/_navigation.c), three per-sample conversions (kinematics/_scalar.c), and the
framer's one-whole-frame path (service/mavlink/_framing.c), the deferred statistics'
gathering buffer (service/vehicle/_rows.c), and a burst of UDP datagrams in one system
call (service/transport/_datagrams.c, Linux).

Everything else is in pyproject.toml. The extensions are optional: where no C compiler is
found, pip installs mavkin without them and the Python references run instead (the
``COMPILED`` of ``mavkin.kinematics.propagators``, ``.complementary_compiled``,
``.navigation`` and ``.scalar``, of ``mavkin.mavlink.framing``, of ``mavkin.vehicle.rows``
and of ``mavkin.transport.udp``, say which).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            f"mavkin.kinematics.{name}",
            [f"kinematics/{name}.c"],
            depends=["kinematics/_kernel.h"],
            # no fused multiply-add: the C must round where the Python reference rounds
            extra_compile_args=["-O2", "-ffp-contract=off"],
            optional=True,
        )
        for name in ("_propagators", "_complementary", "_accelbias", "_navigation", "_scalar")
    ]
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
        Extension(
            "mavkin.transport._datagrams",
            ["service/transport/_datagrams.c"],
            extra_compile_args=["-O2"],
            optional=True,
        ),
    ]
)
