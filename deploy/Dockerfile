# syntax=docker/dockerfile:1.6
# Multi-stage build of the five SIM services. One target per service.
#
# With a registry (Docker, Podman, buildah): the binaries are compiled in a Rust image:
#   docker build -f deploy/Dockerfile --target gateway -t sim/gateway:0.1.0 .
# Without one (this repository's machines): scripts/images makes the Debian base
# with debootstrap, compiles on the host and builds every target with
#   --build-arg BINARIES=prebuilt  (context: bin/sim-<service>, ort/libonnxruntime.so.*)
#
# Services run as the non-root user 10001; OpenCV and ONNX Runtime are present only
# in the images that need them (localization, segmentation); no compiler or headers
# in any runtime image (tests/tests/images.rs checks all of this in the built images).

ARG RUST_VERSION=1.95
ARG DEBIAN=bookworm
ARG ORT_VERSION=1.31.1
# Where the binaries come from: "build" (the Rust image below) or "prebuilt".
ARG BINARIES=build

# ---------------------------------------------------------------- build (registry)
FROM rust:${RUST_VERSION}-${DEBIAN} AS build
RUN apt-get update && apt-get install -y --no-install-recommends \
        libopencv-dev clang libclang-dev protobuf-compiler libprotobuf-dev pkg-config \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked \
        -p sim-gateway -p sim-map-store -p sim-localization -p sim-segmentation -p sim-session \
    && mkdir -p /out/bin \
    && for s in gateway map-store localization segmentation session; do \
           strip -o /out/bin/sim-$s target/release/sim-$s; done

FROM python:3.11-slim-${DEBIAN} AS ort
ARG ORT_VERSION
RUN pip download --no-deps --only-binary=:all: onnxruntime==${ORT_VERSION} -d /w \
    && python -c "import zipfile,glob; zipfile.ZipFile(glob.glob('/w/*.whl')[0]).extractall('/w/x')" \
    && mkdir -p /ort && cp /w/x/onnxruntime/capi/libonnxruntime.so.${ORT_VERSION} /ort/

FROM scratch AS build-artifacts
COPY --from=build /out/bin/ /out/bin/
COPY --from=ort /ort/ /out/ort/

# ---------------------------------------------------------------- prebuilt (no registry)
FROM scratch AS prebuilt-artifacts
COPY bin/ /out/bin/
COPY ort/ /out/ort/

FROM ${BINARIES}-artifacts AS artifacts

# ---------------------------------------------------------------- runtimes
FROM debian:${DEBIAN}-slim AS base
ARG DEBIAN_FRONTEND=noninteractive
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && groupadd --gid 10001 sim \
    && useradd --uid 10001 --gid 10001 --no-create-home --home-dir /nonexistent --shell /usr/sbin/nologin sim
USER 10001:10001
ENV SIM_LOG_FORMAT=json

FROM base AS vision-base
USER root
# Debian's OpenCV pulls in Mesa through libglx0; a headless service never loads
# the GPU drivers (dlopen'ed plugins, with LLVM ~160 MB), so dpkg leaves their
# files out. ldd of the services in the image proves nothing needs them.
RUN printf 'path-exclude %s\n' '/usr/lib/x86_64-linux-gnu/dri/*' '/usr/lib/x86_64-linux-gnu/libLLVM*' \
        '/usr/lib/x86_64-linux-gnu/libz3.so*' >/etc/dpkg/dpkg.cfg.d/headless
RUN apt-get update && apt-get install -y --no-install-recommends \
        libopencv-core406 libopencv-imgproc406 libopencv-features2d406 libopencv-calib3d406 \
        libopencv-imgcodecs406 libopencv-flann406 \
    && rm -rf /var/lib/apt/lists/*
ARG ORT_VERSION
COPY --from=artifacts /out/ort/libonnxruntime.so.${ORT_VERSION} /opt/onnxruntime/libonnxruntime.so.${ORT_VERSION}
# The learned models (xfeat, crack_unet, ...) are data, not code: mount them here.
ENV ORT_DYLIB_PATH=/opt/onnxruntime/libonnxruntime.so.${ORT_VERSION} SIM_MODELS_DIR=/opt/sim/models
USER 10001:10001

FROM base AS gateway
# sim_store::Store::connect opens ./target/sim-objects (the gateway stores no
# object there): it exists, owned by the service user, in the working directory,
# so the gateway also starts on a read-only root filesystem.
USER root
RUN mkdir -p /var/lib/sim/gateway/target/sim-objects/.tmp && chown -R 10001:10001 /var/lib/sim/gateway
WORKDIR /var/lib/sim/gateway
USER 10001:10001
COPY --from=artifacts /out/bin/sim-gateway /usr/local/bin/
ENV SIM_GATEWAY_ADDR=0.0.0.0:50051
EXPOSE 50051
ENTRYPOINT ["/usr/local/bin/sim-gateway"]

FROM base AS map-store
USER root
RUN mkdir -p /var/lib/sim/objects && chown 10001:10001 /var/lib/sim/objects
USER 10001:10001
COPY --from=artifacts /out/bin/sim-map-store /usr/local/bin/
ENV SIM_MAP_STORE_ADDR=0.0.0.0:50052 SIM_OBJECT_STORE=/var/lib/sim/objects
EXPOSE 50052
ENTRYPOINT ["/usr/local/bin/sim-map-store"]

FROM vision-base AS localization
COPY --from=artifacts /out/bin/sim-localization /usr/local/bin/
ENV SIM_LOCALIZATION_ADDR=0.0.0.0:50053
EXPOSE 50053
ENTRYPOINT ["/usr/local/bin/sim-localization"]

FROM vision-base AS segmentation
COPY --from=artifacts /out/bin/sim-segmentation /usr/local/bin/
ENV SIM_SEGMENTATION_ADDR=0.0.0.0:50054
EXPOSE 50054
ENTRYPOINT ["/usr/local/bin/sim-segmentation"]

FROM base AS session
COPY --from=artifacts /out/bin/sim-session /usr/local/bin/
ENV SIM_SESSION_ADDR=0.0.0.0:50055
EXPOSE 50055
ENTRYPOINT ["/usr/local/bin/sim-session"]
