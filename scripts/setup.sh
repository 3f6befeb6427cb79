#!/usr/bin/env bash
# Shared set-up for scripts/demo and scripts/test (sourced, not run).
# Idempotent: installs only what is missing, starts only what is not running.
#   - Debian packages (OpenCV, clang, protoc, PostGIS, NATS, docker-compose)
#   - the ONNX Runtime shared library into .local/ort (from the PyPI wheel)
#   - a PostgreSQL 15 cluster with PostGIS, a `sim` role and a `sim` database
#   - nats-server with JetStream on 127.0.0.1:4222
set -euo pipefail

SIM_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export SIM_ROOT
ORT_VERSION="1.31.1"
PG_MAJOR="15"
log() { printf '\033[1;34m[setup]\033[0m %s\n' "$*"; }

as_root() {
    if [ "$(id -u)" -eq 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else
        echo "need root for: $*" >&2; return 1; fi
}

install_packages() {
    local want=(pkg-config libopencv-dev clang libclang-dev protobuf-compiler libprotobuf-dev
        "postgresql-${PG_MAJOR}" "postgresql-${PG_MAJOR}-postgis-3" postgresql-client
        nats-server docker-compose python3-pip unzip curl libxml2-utils)
    local missing=()
    for p in "${want[@]}"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
    done
    if [ "${#missing[@]}" -gt 0 ]; then
        log "installing packages: ${missing[*]}"
        as_root apt-get update -q
        DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -q --no-install-recommends "${missing[@]}"
    fi
}

install_onnxruntime() {
    local dir="$SIM_ROOT/.local/ort"
    local lib="$dir/onnxruntime/capi/libonnxruntime.so.${ORT_VERSION}"
    if [ ! -f "$lib" ]; then
        log "fetching onnxruntime ${ORT_VERSION} (PyPI wheel)"
        mkdir -p "$dir"
        python3 -m pip download --no-deps --only-binary=:all: "onnxruntime==${ORT_VERSION}" -d "$dir" -q
        unzip -q -o "$dir"/onnxruntime-"${ORT_VERSION}"-*.whl 'onnxruntime/capi/*' -d "$dir"
    fi
    export ORT_DYLIB_PATH="$lib"
}

install_buf() {
    # buf (proto lint) from the npm registry, project-local.
    local dir="$SIM_ROOT/.local/buf"
    if [ ! -x "$dir/node_modules/.bin/buf" ]; then
        if command -v npm >/dev/null; then
            log "installing buf (npm @bufbuild/buf)"
            npm install --silent --no-audit --no-fund --prefix "$dir" @bufbuild/buf@1 >/dev/null
        else
            log "npm not found: buf lint will not run"
        fi
    fi
    export SIM_BUF="$dir/node_modules/.bin/buf"
}

install_rust_tools() {
    # fmt and clippy run in scripts/test; rustup installs them when missing.
    if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
        log "installing rustfmt and clippy (rustup)"
        rustup component add rustfmt clippy
    fi
}

pg_ready() { pg_isready -q -h 127.0.0.1 -p 5432 2>/dev/null; }

start_postgres() {
    if ! pg_ready; then
        if ! pg_lsclusters -h 2>/dev/null | grep -q .; then
            log "creating PostgreSQL ${PG_MAJOR} cluster"
            as_root pg_createcluster "$PG_MAJOR" main
        fi
        local ver name
        read -r ver name _ < <(pg_lsclusters -h | head -n1)
        log "starting PostgreSQL cluster $ver/$name"
        as_root pg_ctlcluster --skip-systemctl-redirect "$ver" "$name" start || true
        for _ in $(seq 1 30); do pg_ready && break; sleep 1; done
        pg_ready || { echo "PostgreSQL did not start" >&2; return 1; }
    fi
    # Role and databases, via the local socket as the postgres superuser
    # (peer auth on Debian; trust on this project's machines).
    local psql=(as_root runuser -u postgres -- psql -v ON_ERROR_STOP=1 -qtA)
    "${psql[@]}" -c "DO \$\$ BEGIN IF NOT EXISTS (SELECT FROM pg_roles WHERE rolname='sim') THEN CREATE ROLE sim LOGIN PASSWORD 'sim' CREATEDB; END IF; END \$\$;"
    # PostGIS in template1, so every database the tests create has it.
    "${psql[@]}" -d template1 -c "CREATE EXTENSION IF NOT EXISTS postgis;"
    if [ "$("${psql[@]}" -c "SELECT 1 FROM pg_database WHERE datname='sim'")" != "1" ]; then
        "${psql[@]}" -c "CREATE DATABASE sim OWNER sim;"
    fi
    export SIM_DATABASE_URL="${SIM_DATABASE_URL:-postgres://sim:sim@127.0.0.1:5432/sim}"
    export SIM_TEST_ADMIN_URL="${SIM_TEST_ADMIN_URL:-postgres://sim:sim@127.0.0.1:5432/postgres}"
}

start_nats() {
    if ! (exec 3<>/dev/tcp/127.0.0.1/4222) 2>/dev/null; then
        log "starting nats-server with JetStream"
        mkdir -p "$SIM_ROOT/target/nats"
        nohup nats-server -a 127.0.0.1 -p 4222 -js -sd "$SIM_ROOT/target/nats" >"$SIM_ROOT/target/nats/nats.log" 2>&1 &
        for _ in $(seq 1 20); do (exec 3<>/dev/tcp/127.0.0.1/4222) 2>/dev/null && break; sleep 0.5; done
    fi
    export SIM_NATS_URL="${SIM_NATS_URL:-nats://127.0.0.1:4222}"
}

sim_setup() {
    install_packages
    install_rust_tools
    install_onnxruntime
    install_buf
    mkdir -p "$SIM_ROOT/target"
    start_postgres
    start_nats
    export SIM_DATA_DIR="${SIM_DATA_DIR:-$SIM_ROOT/../shared/data}"
    export SIM_MODELS_DIR="${SIM_MODELS_DIR:-$SIM_ROOT/../shared/models}"
    if [ ! -d "$SIM_DATA_DIR" ]; then
        log "no data at $SIM_DATA_DIR: data-driven tests print 'skipped: no data' (they fail under CI=true)"
    fi
}
