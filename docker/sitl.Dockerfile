# ArduPilot SITL (copter, its built-in physics), built from a pinned release tag.
# MAVLink on TCP 5760 (SERIAL0), which SITL opens on all interfaces.
FROM ubuntu:22.04
ARG ARDUPILOT_TAG=Copter-4.5.7
ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update && apt-get install -y --no-install-recommends \
        git ca-certificates g++ make python3 python3-pip python3-dev pkg-config \
        && rm -rf /var/lib/apt/lists/*
RUN pip3 install --no-cache-dir empy==3.3.4 future pexpect pymavlink
RUN git clone --depth 1 --branch ${ARDUPILOT_TAG} --recurse-submodules --shallow-submodules \
        https://github.com/ArduPilot/ardupilot.git /ardupilot
WORKDIR /ardupilot
RUN ./waf configure --board sitl && ./waf copter
EXPOSE 5760
# home at CMAC, as in the shared SITL logs; -w wipes the EEPROM for a clean start
ENTRYPOINT ["/ardupilot/build/sitl/bin/arducopter", "--model", "+", "--speedup", "1", \
            "--defaults", "/ardupilot/Tools/autotest/default_params/copter.parm", \
            "--home", "-35.363261,149.165230,584,353", "-w", "-I0"]
