#!/usr/bin/env bash
# Make the local base image for the ringfence Dockerfile when no registry is reachable:
# a minimal Debian bookworm (debootstrap) with python3, python3-venv and python3-pip,
# imported into podman as $RINGFENCE_BASE_IMAGE (default localhost/ringfence-base:bookworm).
#
#   scripts/make-base-image.sh [--force]
#
# Idempotent and cached: does nothing if the image already exists (--force rebuilds it).
# Needs root, debootstrap and podman. The Debian mirror is taken from apt's sources
# (DEBIAN_MIRROR overrides it).
set -euo pipefail
source "$(dirname "$0")/podman-env.sh"

force=0
case "${1:-}" in
  "") ;;
  --force) force=1 ;;
  -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
  *) die "unknown argument '$1' (usage: $0 [--force])" ;;
esac

need podman
if [[ $force == 0 ]] && podman image exists "$BASE_IMAGE"; then
  echo "base image $BASE_IMAGE exists (cached; --force to rebuild)"
  exit 0
fi
[[ $(id -u) == 0 ]] || die "must run as root (debootstrap and chroot need it)"
need debootstrap chroot tar

mirror_from_apt() {
  # the first Debian (not -security) mirror in apt's sources: deb822 "URIs:" or one-line "deb"
  local f line
  for f in /etc/apt/sources.list.d/*.sources /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
    [[ -r $f ]] || continue
    while read -r line; do
      case "$line" in
        URIs:*) set -- ${line#URIs:} ;;
        deb\ *) set -- $(echo "$line" | sed -E 's/^deb +(\[[^]]*\] +)?//') ;;
        *) continue ;;
      esac
      for uri in "$@"; do
        case "$uri" in
          *debian-security*|*security.debian.org*) ;;
          http*://*/debian|http*://*/debian/) echo "${uri%/}"; return 0 ;;
        esac
      done
    done < "$f"
  done
  return 1
}

mirror="${DEBIAN_MIRROR:-$(mirror_from_apt || true)}"
mirror="${mirror:-http://deb.debian.org/debian}"
echo "making $BASE_IMAGE from Debian bookworm ($mirror)"

work="$(mktemp -d /var/tmp/ringfence-base.XXXXXX)"
rootfs="$work/rootfs"
cleanup() {
  # a failed chroot step may leave these mounted
  umount -l "$rootfs/proc" 2>/dev/null || true
  umount -l "$rootfs/dev" 2>/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT

t0=$SECONDS
debootstrap --variant=minbase bookworm "$rootfs" "$mirror" >"$work/debootstrap.log" 2>&1 || {
  tail -n 30 "$work/debootstrap.log" >&2
  die "debootstrap failed (mirror $mirror; set DEBIAN_MIRROR to another)"
}
echo "debootstrap: $((SECONDS - t0)) s"

cp /etc/resolv.conf "$rootfs/etc/resolv.conf"
mount -t proc proc "$rootfs/proc"
mount --bind /dev "$rootfs/dev"
chroot "$rootfs" /usr/bin/env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin DEBIAN_FRONTEND=noninteractive \
  sh -euc '
    apt-get update -q
    apt-get install -y -q --no-install-recommends python3 python3-venv python3-pip ca-certificates
    apt-get clean
    rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin /usr/share/doc/* /usr/share/man/* /usr/share/locale/*
  ' >"$work/chroot.log" 2>&1 || {
  tail -n 30 "$work/chroot.log" >&2
  die "installing python3 in the chroot failed"
}
umount "$rootfs/proc"
umount "$rootfs/dev"
: >"$rootfs/etc/resolv.conf"

tar -C "$rootfs" -c . | podman import -q \
  --change 'CMD ["/bin/bash"]' --change 'ENV LANG=C.UTF-8' - "$BASE_IMAGE" >/dev/null
echo "made $BASE_IMAGE in $((SECONDS - t0)) s ($(podman image inspect --format '{{.Size}}' "$BASE_IMAGE") bytes)"
