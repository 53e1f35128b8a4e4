#!/usr/bin/env bash
# Build the ringfence image on the local base image, offline, from a cached wheel dir.
#
#   scripts/build-image.sh [--iidfile PATH]
#
# 1. the base image (scripts/make-base-image.sh; cached) unless RINGFENCE_BASE_IMAGE names
#    another one that exists;
# 2. a wheel dir of ringfence's dependencies, built on the host with `pip wheel` (the host's
#    pip cache and index settings apply), cached in $RINGFENCE_WHEELS (default .cache/wheels)
#    and rebuilt only when the dependency list or the Python version changes; skipped (the
#    image then installs from the index over the host network) if the host's Python differs
#    from the image's;
# 3. `podman build --build-arg BASE=... -v WHEELS:/wheels:ro -t $RINGFENCE_IMAGE`
#    (default localhost/ringfence:latest); --iidfile PATH also writes the image id to PATH
#    (what the test runs, so that a concurrent build of the same tag cannot swap it).
set -euo pipefail
# shellcheck source=scripts/podman-env.sh
source "$(dirname "$0")/podman-env.sh"
need podman

iid=()
case "${1:-}" in
  "") ;;
  --iidfile) [[ -n ${2:-} ]] || die "--iidfile needs a path"; iid=(--iidfile "$2") ;;
  -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
  *) die "unknown argument '$1' (usage: $0 [--iidfile PATH])" ;;
esac

if ! podman image exists "$BASE_IMAGE"; then
  [[ $BASE_IMAGE == localhost/ringfence-base:* ]] || die "base image $BASE_IMAGE not found"
  "$ROOT/scripts/make-base-image.sh"
fi

PY="${PYTHON:-}"
if [[ -z $PY ]]; then
  if [[ -x $ROOT/.venv/bin/python ]]; then PY="$ROOT/.venv/bin/python"; else PY=python3; fi
fi
WHEELS="${RINGFENCE_WHEELS:-$ROOT/.cache/wheels}"
mkdir -p "$WHEELS"

t0=$SECONDS
img_py="$(podman run --rm --network=none "$BASE_IMAGE" python3 -c \
  'import sys; print("%d.%d" % sys.version_info[:2])')" || die "cannot run python3 in $BASE_IMAGE"
host_py="$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')" \
  || die "cannot run $PY (set PYTHON to a Python >= 3.11 with pip)"
mounts=(-v /etc/ssl/certs/ca-certificates.crt:/etc/ssl/certs/ca-certificates.crt:ro)
if [[ $img_py == "$host_py" ]]; then
  # the build requirement and the runtime dependencies, straight from pyproject.toml
  mapfile -t reqs < <("$PY" - "$ROOT/pyproject.toml" <<'PYEOF'
import sys, tomllib
p = tomllib.load(open(sys.argv[1], "rb"))
print("\n".join(p["build-system"]["requires"] + ["wheel"] + p["project"]["dependencies"]))
PYEOF
  )
  key="py$host_py $(uname -m) ${reqs[*]}"
  if [[ $(cat "$WHEELS/.key" 2>/dev/null || true) != "$key" ]]; then
    echo "building wheels into $WHEELS"
    "$PY" -m pip wheel -q --find-links "$WHEELS" -w "$WHEELS" "${reqs[@]}" \
      || die "pip wheel failed (network or index settings?)"
    printf '%s' "$key" >"$WHEELS/.key"
    echo "wheels: $((SECONDS - t0)) s"
  else
    echo "wheels in $WHEELS are current (cached)"
  fi
  mounts+=(-v "$WHEELS:/wheels:ro")
else
  echo "note: host Python $host_py != image Python $img_py: no wheel cache, pip uses the index" >&2
fi

old="$(podman image inspect --format '{{.Id}}' "$IMAGE" 2>/dev/null || true)"
t1=$SECONDS
podman build -q --network=host "${mounts[@]}" "${iid[@]}" --build-arg BASE="$BASE_IMAGE" \
  -t "$IMAGE" -f "$ROOT/Dockerfile" "$ROOT" >/dev/null || die "podman build failed"
new="$(podman image inspect --format '{{.Id}}' "$IMAGE")"
if [[ -n $old && $old != "$new" ]]; then  # the image it replaced (not its shared layers), if unused
  podman rmi "$old" >/dev/null 2>&1 || true
fi
echo "built $IMAGE in $((SECONDS - t1)) s"
