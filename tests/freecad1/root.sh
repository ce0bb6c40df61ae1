#!/usr/bin/env bash
# FreeCAD 1.0 for the tests: a Debian 13 (trixie) root made from Debian's own packages, beside the
# machine's FreeCAD 0.20 (Debian 12). Needs root (debootstrap, mount, chroot), like apt-get.
#
#   tests/freecad1/root.sh build        make the root when missing (about 2 minutes, 2.5 GB), reused
#   tests/freecad1/root.sh run CMD...   run CMD inside it, with this checkout and ../shared mounted at
#                                       their own paths (a private mount namespace: nothing stays mounted)
#
# The root is kept in .freecad1/root (ignored by git). Inside it, `make install VENV=.venv-freecad1`
# sets the workbench up exactly as on the host (a venv on its Python 3.13 that sees FreeCAD 1.0,
# the checkout linked into its FreeCAD's Mod folder, the KRL post into its macro folder).
set -euo pipefail
CHECKOUT="$(cd "$(dirname "$0")/../.." && pwd)"
ROOT="${REMANU_FREECAD1_ROOT:-$CHECKOUT/.freecad1/root}"
SHARED="$(cd "$CHECKOUT/.." && pwd)/shared"
SUITE=trixie
PACKAGES="freecad-python3 freecad-common libusb-1.0-0 libgomp1 xvfb xauth python3-venv python3-pip make"

mirror() {   # the Debian mirror this machine's apt uses
  local uri
  uri=$(grep -hE '^(URIs:|deb )' /etc/apt/sources.list.d/*.sources /etc/apt/sources.list 2>/dev/null \
        | grep -v security | head -1 | sed -E 's/^URIs: *//; s/^deb (\[[^]]*\] )?//; s/ .*//') || true
  echo "${uri:-http://deb.debian.org/debian}"
}

# Environment a pip or apt inside the root needs from the host (package mirrors, proxies, CAs).
passenv() {
  env | grep -E '^(PIP_[A-Z_]*|SSL_CERT_FILE|SSL_CERT_DIR|REQUESTS_CA_BUNDLE|CURL_CA_BUNDLE|https?_proxy|HTTPS?_PROXY|no_proxy|NO_PROXY)=' || true
}

run() {
  [ -f "$ROOT/.debootstrap-done" ] || { echo "no FreeCAD 1.0 root at $ROOT: run $0 build (make test does)" >&2; exit 2; }
  mapfile -t envs < <(passenv)
  # shellcheck disable=SC2016
  exec unshare --mount --propagation private bash -c '
    set -e
    root=$1 checkout=$2 shared=$3; shift 3
    mount -t proc proc "$root/proc"
    mount --rbind /dev "$root/dev"
    mount -t tmpfs tmpfs "$root/tmp"
    mkdir -p "$root$checkout" "$root/etc/ssl/certs" "$root/opt"
    mount --bind "$checkout" "$root$checkout"
    if [ -d "$shared" ]; then mkdir -p "$root$shared"; mount --bind -o ro "$shared" "$root$shared"; fi
    # the host'"'"'s CA bundle (a proxy'"'"'s CA among them), copied: the root'"'"'s ca-certificates must stay writable
    [ -f /etc/ssl/certs/ca-certificates.crt ] && cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/certs/"
    [ -d /opt ] && mount --bind -o ro /opt "$root/opt"
    [ -f /etc/pip.conf ] && cp /etc/pip.conf "$root/etc/pip.conf"
    cp /etc/resolv.conf "$root/etc/resolv.conf" 2>/dev/null || true
    n=$1; shift; envs=("${@:1:$n}"); shift "$n"
    exec chroot "$root" env -i HOME=/root PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
      LANG=C.UTF-8 "${envs[@]}" "$@"
  ' bash "$ROOT" "$CHECKOUT" "$SHARED" "${#envs[@]}" "${envs[@]}" "$@"
}

build() {
  [ -f "$ROOT/.remanu-ready" ] && return 0
  [ "$(id -u)" = 0 ] || { echo "building the FreeCAD 1.0 root needs root (debootstrap, chroot)" >&2; exit 2; }
  command -v debootstrap >/dev/null || {
    echo "installing debootstrap"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null; }
  if [ ! -f "$ROOT/.debootstrap-done" ]; then
    rm -rf "$ROOT" && mkdir -p "$ROOT"
    echo "making a Debian 13 root for FreeCAD 1.0 in $ROOT (debootstrap $SUITE from $(mirror))"
    debootstrap --variant=minbase "$SUITE" "$ROOT" "$(mirror)" > "$ROOT.debootstrap.log" 2>&1 \
      || { tail -20 "$ROOT.debootstrap.log" >&2; exit 1; }
    touch "$ROOT/.debootstrap-done"
  fi
  echo "installing FreeCAD 1.0 and its companions in the root"
  "$0" run bash -c "export DEBIAN_FRONTEND=noninteractive; dpkg --configure -a && apt-get update -qq \
      && apt-get install -y -qq --no-install-recommends $PACKAGES >/dev/null"
  "$0" run freecadcmd --version | grep -q "FreeCAD 1\." \
    || { echo "the root's freecadcmd is not FreeCAD 1.x" >&2; exit 1; }
  touch "$ROOT/.remanu-ready"
}

case "${1:-}" in
  build) build ;;
  run) shift; run "$@" ;;
  *) echo "usage: $0 build | run CMD..." >&2; exit 2 ;;
esac
