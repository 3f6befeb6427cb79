# syntax=docker/dockerfile:1.6
# Multi-stage build of the five SIM services. One target per service:
#   docker build -f deploy/Dockerfile --target gateway -t sim/gateway .
# Services run as a non-root user; OpenCV and ONNX Runtime are present only in
# the images that need them (localization, segmentation).

ARG RUST_VERSION=1.95
ARG DEBIAN=bookworm
ARG ORT_VERSION=1.31.1

# ---------------------------------------------------------------- build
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
    && mkdir -p /out \
    && cp target/release/sim-gateway target/release/sim-map-store target/release/sim-localization \
          target/release/sim-segmentation target/release/sim-session /out/

# ---------------------------------------------------------------- onnxruntime
FROM python:3.11-slim-${DEBIAN} AS ort
ARG ORT_VERSION
RUN pip download --no-deps --only-binary=:all: onnxruntime==${ORT_VERSION} -d /w \
    && python -c "import zipfile,glob; zipfile.ZipFile(glob.glob('/w/*.whl')[0]).extractall('/w/x')" \
    && mkdir -p /ort && cp /w/x/onnxruntime/capi/libonnxruntime.so.${ORT_VERSION} /ort/

# ---------------------------------------------------------------- runtimes
FROM debian:${DEBIAN}-slim AS base
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home /nonexistent --shell /usr/sbin/nologin sim
USER 10001
ENV SIM_LOG_FORMAT=json

FROM base AS vision-base
USER root
RUN apt-get update && apt-get install -y --no-install-recommends \
        libopencv-core406 libopencv-imgproc406 libopencv-features2d406 libopencv-calib3d406 \
        libopencv-imgcodecs406 libopencv-flann406 \
    && rm -rf /var/lib/apt/lists/*
ARG ORT_VERSION
COPY --from=ort /ort/libonnxruntime.so.${ORT_VERSION} /opt/onnxruntime/libonnxruntime.so.${ORT_VERSION}
ENV ORT_DYLIB_PATH=/opt/onnxruntime/libonnxruntime.so.${ORT_VERSION}
USER 10001

FROM base AS gateway
COPY --from=build /out/sim-gateway /usr/local/bin/
ENV SIM_GATEWAY_ADDR=0.0.0.0:50051
EXPOSE 50051
ENTRYPOINT ["/usr/local/bin/sim-gateway"]

FROM base AS map-store
COPY --from=build /out/sim-map-store /usr/local/bin/
ENV SIM_MAP_STORE_ADDR=0.0.0.0:50052 SIM_OBJECT_STORE=/var/lib/sim/objects
EXPOSE 50052
ENTRYPOINT ["/usr/local/bin/sim-map-store"]

FROM vision-base AS localization
COPY --from=build /out/sim-localization /usr/local/bin/
ENV SIM_LOCALIZATION_ADDR=0.0.0.0:50053
EXPOSE 50053
ENTRYPOINT ["/usr/local/bin/sim-localization"]

FROM vision-base AS segmentation
COPY --from=build /out/sim-segmentation /usr/local/bin/
ENV SIM_SEGMENTATION_ADDR=0.0.0.0:50054
EXPOSE 50054
ENTRYPOINT ["/usr/local/bin/sim-segmentation"]

FROM base AS session
COPY --from=build /out/sim-session /usr/local/bin/
ENV SIM_SESSION_ADDR=0.0.0.0:50055
EXPOSE 50055
ENTRYPOINT ["/usr/local/bin/sim-session"]
