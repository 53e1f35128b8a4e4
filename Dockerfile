# ringfence image: runs the world (`python -m world ...`) or one robot (`python -m agent ...`).
# No registry is needed: pass a local base image with Python >= 3.11, e.g.
#   podman build --build-arg BASE=localhost/debian-python:bookworm -t ringfence .
ARG BASE=python:3.11-slim
FROM ${BASE}
WORKDIR /opt/ringfence
COPY pyproject.toml README.md ./
COPY agent ./agent
COPY world ./world
COPY viz ./viz
COPY ringfence ./ringfence
COPY configs ./configs
RUN python3 -m pip install --no-cache-dir . && useradd --create-home ringfence || true
USER ringfence
ENTRYPOINT ["python3", "-m"]
CMD ["ringfence.cli", "--help"]
