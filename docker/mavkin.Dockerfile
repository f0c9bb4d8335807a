# mavkin, installed the way the README does (pip from the source tree).
FROM python:3.11-slim
WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY service ./service
COPY kinematics ./kinematics
COPY web ./web
# gcc only to build the eight C extensions (the filter's per-sample update and its bias
# Kalman arithmetic, the gyro-only propagators, the dead reckoning, three per-sample
# conversions, the framer's one-frame path, the UDP burst read, the statistics' gathering
# buffer), then removed
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
    && pip install --no-cache-dir . \
    && python -c "from mavkin.kinematics.propagators import COMPILED; assert COMPILED" \
    && python -c "from mavkin.kinematics.complementary_compiled import COMPILED; assert COMPILED" \
    && python -c "from mavkin.kinematics.navigation import COMPILED; assert COMPILED" \
    && python -c "from mavkin.kinematics.scalar import COMPILED; assert COMPILED" \
    && python -c "from mavkin.mavlink.framing import COMPILED; assert COMPILED" \
    && python -c "from mavkin.transport.udp import COMPILED; assert COMPILED" \
    && python -c "from mavkin.vehicle.rows import COMPILED; assert COMPILED" \
    && apt-get purge -y gcc libc6-dev && apt-get autoremove -y && rm -rf /var/lib/apt/lists/* \
    && useradd --create-home mavkin
USER mavkin
WORKDIR /home/mavkin
ENTRYPOINT ["mavkin"]
CMD ["run", "--help"]
