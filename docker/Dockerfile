# SurLens render daemon, in two stages. Build from the repository root:
#     podman build --format docker -f docker/Dockerfile -t surlens .      (or docker build ...)
# scripts/container-test.sh builds it where no registry is reachable (a local debian:12 made with
# debootstrap), runs it and checks it; docs/DEPLOY.md has its figures.
#
# Build arguments:
#   DEBIAN_IMAGE   the Debian 12 base image (default debian:12)
#   SURLENS_CUDA   1: also build the CUDA backend with Debian's CUDA toolkit (contrib/non-free);
#                  the container then needs the NVIDIA container toolkit (docs/DEPLOY.md). 0: CPU
#   SURLENS_DEMO   1: ship the Colin27 demo volume and the atlases of Debian's mricron-data
#                  (about 16 MB); 0: none (give the daemon your own data root and --no-demo)
ARG DEBIAN_IMAGE=debian:12

# ---- build: the toolchain and the -dev packages; nothing of it reaches the runtime image --------
FROM ${DEBIAN_IMAGE} AS build
ARG DEBIAN_FRONTEND=noninteractive
ARG SURLENS_CUDA=0
ARG SURLENS_DEMO=1
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends \
      build-essential cmake ninja-build pkg-config ca-certificates \
      zlib1g-dev libspng-dev libturbojpeg0-dev libtiff-dev libdcmtk-dev libssl-dev \
      libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc libboost1.81-dev \
      libavcodec-dev libavformat-dev libswscale-dev libavutil-dev \
 && if [ "$SURLENS_CUDA" = 1 ]; then \
      sed -i 's/^Components: main$/Components: main contrib non-free non-free-firmware/' \
        /etc/apt/sources.list.d/debian.sources \
      && apt-get update -qq \
      && apt-get install -y -qq --no-install-recommends nvidia-cuda-toolkit g++-11; \
    fi \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
# Only what the daemon is built from (tests, benchmarks and tools stay out).
COPY CMakeLists.txt ./
COPY cmake/ cmake/
COPY proto/ proto/
COPY renderer/ renderer/
COPY cuda/ cuda/
COPY backends/ backends/
COPY bench/ bench/
COPY server/ server/
COPY web-client/ web-client/
# With CUDA: Debian's nvcc (11.8) takes host compilers up to g++ 11; the rest builds with g++ 12.
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DSURLENS_BUILD_TESTS=OFF \
      $([ "$SURLENS_CUDA" = 1 ] && echo -DSURLENS_ENABLE_CUDA=ON -DCMAKE_CUDA_HOST_COMPILER=g++-11 \
        || echo -DSURLENS_ENABLE_CUDA=OFF) \
 && cmake --build /build --target surlens-server \
 && strip /build/server/surlens-server
# The install tree: the daemon finds web-client/ and data/ beside the folder that holds it.
RUN mkdir -p /opt/surlens/bin /opt/surlens/data \
 && cp /build/server/surlens-server /opt/surlens/bin/ \
 && cp -r web-client /opt/surlens/web-client \
 && if [ "$SURLENS_DEMO" = 1 ]; then \
      apt-get update -qq && cd /tmp && apt-get download -qq mricron-data \
      && dpkg -x mricron-data_*.deb x && mkdir -p /opt/surlens/data/mricron \
      && cp x/usr/share/mricron/templates/* /opt/surlens/data/mricron/ \
      && rm -rf /tmp/x /tmp/*.deb /var/lib/apt/lists/*; \
    fi

# ---- runtime: the shared libraries the daemon loads, the web client, the demo ------------------
FROM ${DEBIAN_IMAGE}
ARG DEBIAN_FRONTEND=noninteractive
ARG SURLENS_CUDA=0
# The daemon's libraries (ldd of surlens-server, by package) and FFmpeg's, which it loads at run
# time for rotation movies (server/mp4_writer.h); curl for the HEALTHCHECK;
# ca-certificates for a PACS over HTTPS. With CUDA: nvJPEG, which the daemon loads at run time
# (the CUDA runtime is linked in statically; the driver comes from the host through the NVIDIA
# container toolkit).
RUN apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libdcmtk17 libturbojpeg0 libspng0 libssl3 \
      libavcodec59 libavformat59 libswscale6 libavutil57 \
      ca-certificates curl \
 && if [ "$SURLENS_CUDA" = 1 ]; then \
      sed -i 's/^Components: main$/Components: main contrib non-free non-free-firmware/' \
        /etc/apt/sources.list.d/debian.sources \
      && apt-get update -qq \
      && apt-get install -y -qq --no-install-recommends libnvjpeg11; \
    fi \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin /usr/share/doc/* /usr/share/man/*
COPY --from=build /opt/surlens /opt/surlens
RUN ln -s /opt/surlens/bin/surlens-server /usr/local/bin/surlens-server \
 && useradd --system --uid 999 --home-dir /var/lib/surlens --create-home \
      --shell /usr/sbin/nologin surlens
# The state (volumes, DICOM archive) lives in a volume; everything else may be read-only
# (`--read-only --tmpfs /tmp`): the code and data belong to root.
USER surlens
VOLUME /var/lib/surlens
ENV SURLENS_STATE_DIR=/var/lib/surlens
EXPOSE 50051 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
  CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
# Listens on every interface inside the container. Any flag can also be given as SURLENS_<FLAG>
# in the environment (SURLENS_TOKEN_FILE, SURLENS_PACS_DICOMWEB, ...; surlens-server --help);
# extra flags go after the image name.
ENTRYPOINT ["surlens-server", "--host", "0.0.0.0", "--grpc-port", "50051", "--http-port", "8080"]
CMD []
