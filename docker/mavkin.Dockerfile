# mavkin, installed the way the README does (pip from the source tree, into a venv).
# BASE: any Debian-like image with python3 (>= 3.11) and its venv module; the default
# is Docker Hub's. The compose test builds it on a Debian image made from Debian's
# packages alone (docker/ci-base.sh), where Docker Hub cannot be reached.
ARG BASE=python:3.11-slim
FROM ${BASE}
WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY service ./service
COPY kinematics ./kinematics
COPY web ./web
COPY docker/zenoh-router.py /opt/zenoh-router.py
ENV PATH=/opt/mavkin/bin:$PATH
# gcc only to build the compiled kernels (docs/architecture.md: Cython's from their .py
# files, with Cython from PyPI in pip's build environment, and the C ones), then removed
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
    && python3 -m venv /opt/mavkin \
    && pip install --no-cache-dir . \
    && python -c "from mavkin.kinematics.propagators import COMPILED; assert COMPILED" \
    && python -c "from mavkin.kinematics.navigation import COMPILED; assert COMPILED" \
    && python -c "from mavkin.kinematics.scalar import COMPILED; assert COMPILED" \
    && python -c "from mavkin.kinematics.accelbias_kf import COMPILED; assert COMPILED" \
    && python -c "from mavkin.kinematics.eskf import COMPILED; assert COMPILED" \
    && python -c "from mavkin.mavlink.framing import COMPILED; assert COMPILED" \
    && python -c "from mavkin.vehicle.rows import COMPILED; assert COMPILED" \
    && apt-get purge -y gcc libc6-dev && apt-get autoremove -y && rm -rf /var/lib/apt/lists/* \
    && useradd --create-home mavkin
USER mavkin
WORKDIR /home/mavkin
ENTRYPOINT ["mavkin"]
CMD ["run", "--help"]
