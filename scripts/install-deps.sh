#!/usr/bin/env bash
# Installs the system packages Volley builds against, if any is missing:
# IPOPT and CBC (with their headers), pkg-config, cmake and libclang; and
# chromium with a font, for the replay's headless-browser test (which
# skips without it).
# Idempotent: does nothing when every package is installed (per dpkg -s).
# Runs apt-get as root, or through sudo when not root.
set -euo pipefail

packages=(coinor-libipopt-dev coinor-libcbc-dev pkg-config cmake libclang-dev chromium fonts-dejavu-core)

missing=()
for p in "${packages[@]}"; do
    if ! dpkg -s "$p" >/dev/null 2>&1; then
        missing+=("$p")
    fi
done

if [ "${#missing[@]}" -eq 0 ]; then
    echo "install-deps: all system packages present (${packages[*]})"
    exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
    as_root=()
elif command -v sudo >/dev/null 2>&1; then
    as_root=(sudo)
else
    echo "install-deps: missing ${missing[*]}, and not root and no sudo: install them as root" >&2
    exit 1
fi

echo "install-deps: missing ${missing[*]}: running apt-get update and apt-get install -y"
"${as_root[@]}" apt-get update
"${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y "${missing[@]}"
echo "install-deps: installed ${missing[*]}"
