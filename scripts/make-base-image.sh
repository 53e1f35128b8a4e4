#!/usr/bin/env bash
# Make the local base image for the ringfence Dockerfile when no registry is reachable:
# a minimal Debian bookworm (debootstrap) with python3, python3-venv and python3-pip,
# imported into podman as $RINGFENCE_BASE_IMAGE (default localhost/ringfence-base:bookworm).
#
#   scripts/make-base-image.sh [--force]
#
# Idempotent and cached: does nothing if the image already exists (--force rebuilds it).
# Needs root, debootstrap, chroot and podman. The Debian mirror is taken from apt's sources
# (DEBIAN_MIRROR overrides it).
set -euo pipefail
# shellcheck source=scripts/podman-env.sh
source "$(dirname "$0")/podman-env.sh"

force=0
case "${1:-}" in
  "") ;;
  --force) force=1 ;;
  -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
  *) die "unknown argument '$1' (usage: $0 [--force])" ;;
esac

need podman
old=""
if podman image exists "$BASE_IMAGE"; then
  if [[ $force == 0 ]]; then
    echo "base image $BASE_IMAGE exists (cached; --force to rebuild)"
    exit 0
  fi
  old="$(podman image inspect --format '{{.Id}}' "$BASE_IMAGE")"
fi
[[ $(id -u) == 0 ]] || die "must run as root (debootstrap and chroot need it)"
need debootstrap chroot tar

mirror_from_apt() {
  # the first Debian (not -security) mirror in apt's sources: deb822 "URIs:" or one-line "deb"
  local f line uri
  local -a uris
  for f in /etc/apt/sources.list.d/*.sources /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
    [[ -r $f ]] || continue
    while read -r line; do
      case "$line" in
        URIs:*) read -ra uris <<<"${line#URIs:}" ;;
        deb\ *) read -ra uris <<<"$(sed -E 's/^deb +(\[[^]]*\] +)?//' <<<"$line")" ;;
        *) continue ;;
      esac
      for uri in "${uris[@]}"; do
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
trap 'rm -rf "$work"' EXIT

# one debootstrap run installs python3 too (--include resolves its dependencies, no
# recommends), so no apt-get in a chroot, no second download of the package lists
t0=$SECONDS
debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates \
  bookworm "$rootfs" "$mirror" >"$work/debootstrap.log" 2>&1 || {
  tail -n 30 "$work/debootstrap.log" >&2
  die "debootstrap failed (mirror $mirror; set DEBIAN_MIRROR to another)"
}
echo "debootstrap: $((SECONDS - t0)) s"
chroot "$rootfs" python3 -c "import ensurepip, venv" || die "python3 in the new rootfs does not work"
rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/* \
  "$rootfs"/usr/share/doc/* "$rootfs"/usr/share/man/* "$rootfs"/usr/share/locale/*
: >"$rootfs/etc/resolv.conf"

tar -C "$rootfs" -c . | podman import -q \
  --change 'CMD ["/bin/bash"]' --change 'ENV LANG=C.UTF-8' - "$BASE_IMAGE" >/dev/null
if [[ -n $old ]]; then  # the image it replaced, unless images built on it still need it
  podman rmi "$old" >/dev/null 2>&1 || true
fi
echo "made $BASE_IMAGE in $((SECONDS - t0)) s ($(podman image inspect --format '{{.Size}}' "$BASE_IMAGE") bytes)"
