#!/usr/bin/env bash
# The base image of the compose test, from Debian's packages alone: where Docker Hub
# cannot be reached, `debootstrap` makes a Debian bookworm root with Python and a C
# compiler, and `docker import` turns it into the image named below. mavkin's image
# builds on it (docker/mavkin.Dockerfile, BASE=...), and the SITL service of
# docker/compose.ci.yml runs ArduPilot's binary from ../shared/sitl in it. An image
# already there is kept: a second run on the same machine takes a few seconds.
set -euo pipefail
IMAGE="${1:-mavkin-base:bookworm}"
MIRROR="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"

if docker image inspect "$IMAGE" >/dev/null 2>&1; then
    echo "ci-base: $IMAGE is there"
    exit 0
fi
root="$(mktemp -d /tmp/mavkin-rootfs.XXXXXX)"
trap 'rm -rf "$root"' EXIT
echo "ci-base: debootstrap bookworm into $root"
debootstrap --variant=minbase \
    --include=python3,python3-venv,python3-dev,gcc,libc6-dev,libstdc++6,ca-certificates \
    bookworm "$root" "$MIRROR" >/dev/null
# the host's certificate bundle, so that pip in the image trusts what pip here trusts
cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/certs/ca-certificates.crt"
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
tar -C "$root" -c . | docker import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'CMD ["/bin/bash"]' - "$IMAGE" >/dev/null
echo "ci-base: $IMAGE made"
