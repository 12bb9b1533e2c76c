# SurLens render daemon. Build from the repository root:
#     docker build -f docker/Dockerfile -t surlens .
# Same recipe as CI: scripts/setup.sh installs the Debian packages and fetches the demo data, then
# the CMake commands of scripts/test.sh build the daemon.
FROM debian:12

ARG DEBIAN_FRONTEND=noninteractive
# 1: also install Debian's CUDA toolkit (contrib/non-free) so that the CUDA backend is built; the
# container then needs the NVIDIA runtime (see compose.yaml). 0: CPU backend only.
ARG SURLENS_CUDA=0

RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends ca-certificates curl \
 && if [ "$SURLENS_CUDA" = 1 ]; then \
      sed -i 's/^Components: main$/Components: main contrib non-free non-free-firmware/' \
        /etc/apt/sources.list.d/debian.sources \
      && apt-get update -qq \
      && apt-get install -y -qq --no-install-recommends nvidia-cuda-toolkit; \
    fi \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/surlens
COPY . .
# Packages and demo data (no browser: the image serves the web client, it does not test it).
RUN SURLENS_SETUP_BROWSER=0 scripts/setup.sh && rm -rf /var/lib/apt/lists/*
RUN rm -rf build \
 && cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DSURLENS_BUILD_TESTS=OFF \
 && cmake --build build --target surlens-server \
 && ln -s /opt/surlens/build/server/surlens-server /usr/local/bin/surlens-server

# An unprivileged user owns only the state folder; the code and data are read-only to it.
RUN useradd --system --home-dir /var/lib/surlens --create-home --shell /usr/sbin/nologin surlens
USER surlens
VOLUME /var/lib/surlens

ENV SURLENS_STATE_DIR=/var/lib/surlens
EXPOSE 50051 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1

# Listens on every interface inside the container; the web client, data/ and the Colin27 demo come
# from /opt/surlens. Extra flags (e.g. --token-file /run/secrets/surlens_token) go after the image
# name or in compose's `command:`.
ENTRYPOINT ["surlens-server", "--host", "0.0.0.0", "--grpc-port", "50051", "--http-port", "8080"]
CMD []
