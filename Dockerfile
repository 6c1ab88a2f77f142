# wfw: the REST service (`wfw serve`: API and a local worker) in a slim image.
#   docker build -t wfw .
#   docker run -p 8000:8000 -v wfw-data:/data wfw
# More workers against the same data volume (or WFW_DATABASE_URL + WFW_REDIS_URL):
#   docker run -v wfw-data:/data wfw wfw worker

# --- build: the wheel (Rust core + the Python packages) with maturin -------------------------------
FROM rust:1-slim-bookworm AS build
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
RUN apt-get update \
    && apt-get install -y --no-install-recommends python3 python3-venv python3-dev \
    && rm -rf /var/lib/apt/lists/*
RUN python3 -m venv /opt/build && /opt/build/bin/pip install "maturin==1.16.0"
WORKDIR /src
COPY Cargo.toml Cargo.lock pyproject.toml README.md ./
COPY solver ./solver
COPY synthesis ./synthesis
COPY service ./service
COPY audit ./audit
RUN /opt/build/bin/maturin build --release --locked --strip --out /dist

# --- runtime: slim Python, the wheel, a non-root user -----------------------------------------------
FROM python:3.11-slim-bookworm AS runtime
ARG WFW_EXTRAS="service,synth,redis,postgres"
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    WFW_DATA_DIR=/data
RUN groupadd --system --gid 10001 wfw \
    && useradd --system --uid 10001 --gid wfw --create-home --home-dir /home/wfw wfw \
    && mkdir -p /data \
    && chown wfw:wfw /data
COPY --from=build /dist/ /tmp/dist/
COPY docker/constraints.txt /tmp/constraints.txt
# Every dependency is pinned by the constraints file; the wheel is a local file (DL3013).
# hadolint ignore=DL3013
RUN set -- /tmp/dist/wfw-*.whl \
    && pip install --no-compile --constraint /tmp/constraints.txt "$1[${WFW_EXTRAS}]" \
    && rm -rf /tmp/dist /tmp/constraints.txt
USER 10001:10001
WORKDIR /home/wfw
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4).status == 200 else 1)"]
CMD ["wfw", "serve", "--host", "0.0.0.0", "--port", "8000"]
