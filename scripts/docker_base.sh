#!/usr/bin/env bash
# Build a local base image for the Dockerfile from Debian's own packages, for machines that reach a Debian mirror
# but not Docker Hub: debootstrap a minimal root with Debian's Python 3.11 and the runtime libraries the image
# needs, then `docker import` it. Idempotent: an existing image of that tag is kept unless FORCE=1.
#
#   sudo bash scripts/docker_base.sh                  # -> dapper-base:bookworm
#   DAPPER_BASE_IMAGE=dapper-base:bookworm docker compose build   # see README.md, "Docker"
#
# Environment (defaults in brackets):
#   BASE_TAG  the image to make [dapper-base:bookworm]     SUITE   Debian release [bookworm] (its python3 is 3.11)
#   MIRROR    Debian mirror [http://deb.debian.org/debian]  SECURITY_MIRROR [http://deb.debian.org/debian-security]
#   ROOT_DIR  where the root is built [a fresh temporary folder, removed afterwards]
#   FORCE=1   rebuild even if BASE_TAG exists                UPGRADE=0  skip the security and point-release upgrade
#   EXTRA_CA_CERTS  space-separated PEM files of extra certificate authorities to trust (a TLS-inspecting proxy's:
#             without them pip in the build fails with CERTIFICATE_VERIFY_FAILED); pip in the image uses the
#             system store (PIP_CERT), as Debian's own pip does
set -euo pipefail

BASE_TAG=${BASE_TAG:-dapper-base:bookworm}
SUITE=${SUITE:-bookworm}
MIRROR=${MIRROR:-http://deb.debian.org/debian}
SECURITY_MIRROR=${SECURITY_MIRROR:-http://deb.debian.org/debian-security}
FORCE=${FORCE:-0}
UPGRADE=${UPGRADE:-1}
# python3-venv: Debian's pip is "externally managed", so the Dockerfile installs into a venv at /opt/venv.
# libegl1, libgl1-mesa-dri: offscreen EGL rendering (MUJOCO_GL=egl); libgomp1: torch's OpenMP.
PACKAGES=python3,python3-venv,python3-pip,ca-certificates,libegl1,libgl1-mesa-dri,libgomp1

say() { printf '[docker_base] %s\n' "$*"; }

if [ "$(id -u)" -ne 0 ]; then
    say "debootstrap and chroot need root: run this as root (sudo)." >&2
    exit 1
fi
if ! command -v docker >/dev/null 2>&1 || ! docker info >/dev/null 2>&1; then
    say "docker is missing or its daemon is not running (docker info failed)." >&2
    exit 1
fi
if [ "$FORCE" != 1 ] && docker image inspect "$BASE_TAG" >/dev/null 2>&1; then
    say "$BASE_TAG exists already ($(docker image inspect -f '{{.Created}}' "$BASE_TAG")); FORCE=1 rebuilds it."
    exit 0
fi
if ! command -v debootstrap >/dev/null 2>&1; then
    say "installing debootstrap (apt-get)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap
fi

cleanup_root=0
if [ -z "${ROOT_DIR:-}" ]; then
    ROOT_DIR=$(mktemp -d /var/tmp/dapper-base.XXXXXX)
    cleanup_root=1
fi
mounted=()
cleanup() {
    for m in "${mounted[@]}"; do umount -l "$m" 2>/dev/null || true; done
    if [ "$cleanup_root" = 1 ]; then rm -rf --one-file-system "$ROOT_DIR"; fi
}
trap cleanup EXIT

if [ -x "$ROOT_DIR/usr/bin/python3" ] && [ -f "$ROOT_DIR/.dapper-base-done" ]; then
    say "reusing the root in $ROOT_DIR"
else
    say "debootstrap $SUITE (minbase + $PACKAGES) from $MIRROR into $ROOT_DIR"
    debootstrap --variant=minbase --include="$PACKAGES" "$SUITE" "$ROOT_DIR" "$MIRROR"
    touch "$ROOT_DIR/.dapper-base-done"
fi

say "writing apt sources ($SUITE, $SUITE-updates, $SUITE-security)"
cat > "$ROOT_DIR/etc/apt/sources.list" <<EOF
deb $MIRROR $SUITE main
deb $MIRROR $SUITE-updates main
deb $SECURITY_MIRROR $SUITE-security main
EOF
# Keep the image small, like the official slim images: no documentation, no apt caches.
cat > "$ROOT_DIR/etc/dpkg/dpkg.cfg.d/01-nodoc" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
EOF
cp /etc/resolv.conf "$ROOT_DIR/etc/resolv.conf"
if [ -n "${EXTRA_CA_CERTS:-}" ]; then
    for f in $EXTRA_CA_CERTS; do
        say "trusting the extra certificate authority $f"
        install -m 644 "$f" "$ROOT_DIR/usr/local/share/ca-certificates/$(basename "${f%.*}").crt"
    done
    chroot "$ROOT_DIR" update-ca-certificates
fi
if [ "$UPGRADE" = 1 ]; then
    say "apt-get upgrade inside the root (security and point-release fixes)"
    for m in proc sys dev; do
        mount --bind "/$m" "$ROOT_DIR/$m"
        mounted=("$ROOT_DIR/$m" "${mounted[@]}")
    done
    chroot "$ROOT_DIR" /usr/bin/env DEBIAN_FRONTEND=noninteractive bash -c \
        'apt-get update -qq && apt-get upgrade -y -qq && apt-get clean'
    for m in "${mounted[@]}"; do umount -l "$m"; done
    mounted=()
fi
rm -rf "$ROOT_DIR"/var/lib/apt/lists/* "$ROOT_DIR"/var/cache/apt/*.bin "$ROOT_DIR"/var/cache/apt/archives/*.deb \
    "$ROOT_DIR"/usr/share/doc/*/changelog* "$ROOT_DIR"/usr/share/man/* "$ROOT_DIR/.dapper-base-done"
: > "$ROOT_DIR/etc/resolv.conf"

say "checking the root: $(chroot "$ROOT_DIR" python3 --version), venv: $(chroot "$ROOT_DIR" python3 -c 'import ensurepip, venv; print("ok")')"
say "docker import -> $BASE_TAG"
tar --numeric-owner -C "$ROOT_DIR" -c . | docker import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'ENV LANG=C.UTF-8' \
    --change 'ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt' \
    --change 'CMD ["python3"]' \
    --message "debootstrap $SUITE minbase + $PACKAGES (scripts/docker_base.sh)" \
    - "$BASE_TAG"
say "done: $BASE_TAG, $(docker image inspect -f '{{.Size}}' "$BASE_TAG" | awk '{printf "%.0f MB", $1/1e6}')"
say "build on it: DAPPER_BASE_IMAGE=$BASE_TAG docker compose build (README.md, Docker)"
