# ringfence image: runs the world or one robot by command (the entrypoint is `python3 -m`):
#   podman run IMAGE world --config configs/small.toml --run-id R --listen tcp/0.0.0.0:7447 ...
#   podman run IMAGE agent --config configs/small.toml --run-id R --id 2 --connect tcp/world:7447 ...
#   podman run IMAGE ringfence.cli sim configs/small.toml
# BASE: any image with Python >= 3.11 and the venv module. The default needs a registry; without
# one, make a local base first (scripts/make-base-image.sh) and use scripts/build-image.sh, i.e.
#   podman build --build-arg BASE=localhost/ringfence-base:bookworm -v WHEELS:/wheels:ro -t ringfence .
# If /wheels holds wheels (scripts/build-image.sh mounts a wheel dir built on the host with
# `pip wheel`), pip installs from it offline; otherwise from the index (needs the network).
ARG BASE=python:3.11-slim

# the dependency list alone, so that the layer installing it is rebuilt only when it changes
# (not on every edit of pyproject.toml)
FROM ${BASE} AS requirements
COPY pyproject.toml /tmp/
RUN python3 -c "import tomllib; p = tomllib.load(open('/tmp/pyproject.toml', 'rb')); \
print('\n'.join(p['build-system']['requires'] + ['wheel'] + p['project']['dependencies']))" \
    > /tmp/requirements.txt

FROM ${BASE}
ENV VIRTUAL_ENV=/opt/venv PATH=/opt/venv/bin:$PATH PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 NUMBA_CACHE_DIR=/opt/numba-cache
RUN python3 -m venv /opt/venv \
 && (id ringfence >/dev/null 2>&1 || useradd --create-home --uid 1000 ringfence)
WORKDIR /opt/ringfence
COPY --from=requirements /tmp/requirements.txt /tmp/
RUN if ls /wheels/*.whl >/dev/null 2>&1; then set -- --no-index --find-links /wheels; fi \
 && pip install --no-cache-dir "$@" -r /tmp/requirements.txt
COPY pyproject.toml ./
COPY core ./core
COPY runtime ./runtime
COPY agent ./agent
COPY world ./world
COPY viz ./viz
COPY ringfence ./ringfence
COPY configs ./configs
COPY README.md ./
# importing core.planner.rrt and core.model.collision compiles the numba kernels
# (core/model/jit.py) into
# NUMBA_CACHE_DIR once, here, so that no container compiles them at start
RUN pip install --no-cache-dir --no-deps --no-build-isolation . \
 && python3 -c "import agent, world, viz, ringfence, zenoh, numpy, scipy, core.planner.rrt, core.model.collision" \
 && rm -rf build *.egg-info && mkdir -p /out && chown ringfence /out \
 && chown -R ringfence /opt/numba-cache
USER ringfence
ENTRYPOINT ["python3", "-m"]
CMD ["ringfence.cli", "--help"]
