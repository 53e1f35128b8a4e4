# shellcheck shell=bash disable=SC2034  # (variables for the scripts that source this)
# Sourced by ringfence's container scripts (bash): common settings and helpers.
#   ROOT             the repository
#   CONTAINERS_CONF  scripts/containers.conf unless already set (runtime and limits: one place)
#   BASE_IMAGE       the local base image (RINGFENCE_BASE_IMAGE, default
#                    localhost/ringfence-base:bookworm)
#   IMAGE            the ringfence image (RINGFENCE_IMAGE, default localhost/ringfence:latest)
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export CONTAINERS_CONF="${CONTAINERS_CONF:-$ROOT/scripts/containers.conf}"
BASE_IMAGE="${RINGFENCE_BASE_IMAGE:-localhost/ringfence-base:bookworm}"
IMAGE="${RINGFENCE_IMAGE:-localhost/ringfence:latest}"

die() {
  echo "$(basename "$0"): error: $*" >&2
  exit 1
}

need() {
  local cmd
  for cmd in "$@"; do
    command -v "$cmd" >/dev/null 2>&1 || die "'$cmd' not found; install it (Debian: apt-get install $cmd)"
  done
}
