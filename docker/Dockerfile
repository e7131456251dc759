# syntax=docker/dockerfile:1
# asymface: multi-stage build. The builder installs the pinned runtime lock (hash-checked; it holds the
# redis and osc extras, so Redis hubs and `asymface vmc` work) into a venv, then the Python client (the osc
# extra's: `asymface vmc` reads its stream) and the service from this repository; the final image copies
# only that venv and runs as an unprivileged user.
FROM python:3.11-slim-bookworm AS builder
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
RUN python -m venv /opt/asymface
COPY requirements/runtime.lock requirements/runtime.lock
RUN /opt/asymface/bin/pip install --no-deps --require-hashes -r requirements/runtime.lock
COPY pyproject.toml README.md LICENSE ./
COPY clients/python clients/python
COPY service service
RUN /opt/asymface/bin/pip install --no-deps ./clients/python ".[redis,osc]"

FROM python:3.11-slim-bookworm
LABEL org.opencontainers.image.title="asymface" \
      org.opencontainers.image.description="Asymmetric facial expressions from Valence-Arousal-Dominance"
RUN groupadd --system --gid 10001 asymface \
    && useradd --system --uid 10001 --gid 10001 --no-create-home asymface
COPY --from=builder /opt/asymface /opt/asymface
ENV PATH=/opt/asymface/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    ASYMFACE_HOST=0.0.0.0 \
    ASYMFACE_PORT=8000
USER 10001:10001
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen(f'http://127.0.0.1:{os.environ.get(\"ASYMFACE_PORT\", \"8000\")}/healthz', timeout=2)"]
CMD ["asymface", "serve"]
