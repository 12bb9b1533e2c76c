#!/usr/bin/env bash
# Installs every Debian package SurLens needs and fetches the demo data into ./data (ignored by git).
# Idempotent and non-interactive; run as root (or with sudo available).
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi

PACKAGES=(
  build-essential cmake pkg-config ninja-build ccache git ca-certificates
  zlib1g-dev libspng-dev libturbojpeg0-dev libtiff-dev
  libdcmtk-dev dcmtk orthanc orthanc-dicomweb iproute2 util-linux
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc
  libboost1.81-dev
  libavcodec-dev libavformat-dev libswscale-dev libavutil-dev ffmpeg
  libgtest-dev libgmock-dev libbenchmark-dev
  clang libclang-rt-14-dev clang-tidy
  python3 python3-pydicom python3-numpy python3-pil openssl
  admesh python3-vtk9 xvfb xauth
)
# SURLENS_SETUP_CONTAINER=1: also what scripts/container-test.sh, scripts/lab-stack-test.sh and
# scripts/scale-out-test.sh build and run with: podman and compose (with the CNI plugin that lets
# the stack's containers find each other by service name), the base image's debootstrap, HAProxy.
if [ "${SURLENS_SETUP_CONTAINER:-0}" = 1 ]; then
  PACKAGES+=(podman runc debootstrap podman-compose golang-github-containernetworking-plugin-dnsname haproxy)
fi
if [ "${SURLENS_SETUP_BROWSER:-1}" = 1 ]; then
  PACKAGES+=(chromium)
  command -v npm >/dev/null || PACKAGES+=(nodejs npm)
fi

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  $SUDO apt-get update -qq
  # Orthanc's package would start a system service listening on every interface: the tests run
  # their own Orthanc on loopback instead, so no package may start a service here.
  added_policy=0
  if [ ! -e /usr/sbin/policy-rc.d ]; then
    printf '#!/bin/sh\nexit 101\n' | $SUDO tee /usr/sbin/policy-rc.d >/dev/null
    $SUDO chmod 755 /usr/sbin/policy-rc.d
    added_policy=1
  fi
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
  if [ "$added_policy" = 1 ]; then $SUDO rm -f /usr/sbin/policy-rc.d; fi
fi

# Demo and test data: Colin27 and the atlases from Debian's mricron-data.
if [ ! -f data/mricron/ch2better.nii.gz ]; then
  echo "setup: fetching mricron-data"
  tmp=$(mktemp -d)
  (cd "$tmp" && apt-get download mricron-data >/dev/null && dpkg -x mricron-data_*.deb x)
  mkdir -p data/mricron
  cp "$tmp"/x/usr/share/mricron/templates/* data/mricron/
  rm -rf "$tmp"
fi

# pydicom's real DICOM test files.
if [ ! -e data/pydicom ]; then
  src=$(/usr/bin/python3 -c 'import pydicom, os; print(os.path.join(os.path.dirname(pydicom.__file__), "data", "test_files"))')
  ln -s "$src" data/pydicom
fi
echo "setup: done (data in $(pwd)/data)"
