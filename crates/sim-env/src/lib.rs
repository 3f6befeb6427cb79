//! Names of every environment variable SIM reads, and the only place a
//! `SIM_` name is written (a tidy test checks it). Server settings are also CLI
//! flags: flags override variables, variables override defaults. This crate
//! has no dependencies, so library crates (sim-data) and benches use it too;
//! servers reach it as `sim_kit::env`.

/// Log format: `human` (default) or `json`.
pub const LOG_FORMAT: &str = "SIM_LOG_FORMAT";
/// `tracing` env-filter directive, e.g. `info,sim_gateway=debug`.
pub const LOG: &str = "SIM_LOG";
/// Per-request timeout in seconds (a client's `grpc-timeout` may be shorter).
pub const REQUEST_TIMEOUT_SECS: &str = "SIM_REQUEST_TIMEOUT_SECS";
/// Maximum requests in flight per server before callers wait.
pub const CONCURRENCY_LIMIT: &str = "SIM_CONCURRENCY_LIMIT";
/// Maximum size of one decoded gRPC message in bytes.
pub const MAX_MESSAGE_BYTES: &str = "SIM_MAX_MESSAGE_BYTES";
/// Shared secret the gateway signs principals with and backends verify.
pub const INTERNAL_SECRET: &str = "SIM_INTERNAL_SECRET";
/// Seconds to let in-flight calls finish on SIGTERM/SIGINT.
pub const SHUTDOWN_GRACE_SECS: &str = "SIM_SHUTDOWN_GRACE_SECS";

/// PostgreSQL URL of the map store (and the gateway's token table).
pub const DATABASE_URL: &str = "SIM_DATABASE_URL";
/// Maximum pooled database connections.
pub const DATABASE_MAX_CONNECTIONS: &str = "SIM_DATABASE_MAX_CONNECTIONS";
/// Object store for large assets: a local directory (`file:///path` or a path).
pub const OBJECT_STORE: &str = "SIM_OBJECT_STORE";

/// Gateway listen address (default `127.0.0.1:50051`).
pub const GATEWAY_ADDR: &str = "SIM_GATEWAY_ADDR";
/// Bootstrap admin token accepted by the gateway in addition to stored tokens.
pub const BOOTSTRAP_TOKEN: &str = "SIM_BOOTSTRAP_TOKEN";
/// Backend URLs the gateway routes to.
pub const MAP_STORE_URL: &str = "SIM_MAP_STORE_URL";
pub const LOCALIZATION_URL: &str = "SIM_LOCALIZATION_URL";
pub const SEGMENTATION_URL: &str = "SIM_SEGMENTATION_URL";
pub const SESSION_URL: &str = "SIM_SESSION_URL";
/// HTTP/2 connections the gateway keeps to each backend (default 4); calls
/// are spread over them round robin.
pub const GATEWAY_BACKEND_CONNECTIONS: &str = "SIM_GATEWAY_BACKEND_CONNECTIONS";

/// Listen addresses of the backends.
pub const MAP_STORE_ADDR: &str = "SIM_MAP_STORE_ADDR";
pub const LOCALIZATION_ADDR: &str = "SIM_LOCALIZATION_ADDR";
pub const SEGMENTATION_ADDR: &str = "SIM_SEGMENTATION_ADDR";
pub const SESSION_ADDR: &str = "SIM_SESSION_ADDR";

/// Directory of the shared real data sets (default `../shared/data`).
pub const DATA_DIR: &str = "SIM_DATA_DIR";
/// Path of `libonnxruntime.so` (read by `ort` as `ORT_DYLIB_PATH`).
pub const ORT_DYLIB_PATH: &str = "ORT_DYLIB_PATH";
/// Largest decoded image a service accepts, in pixels.
pub const MAX_IMAGE_PIXELS: &str = "SIM_MAX_IMAGE_PIXELS";

/// Directory of the shared ONNX models (default `../shared/models`).
pub const MODELS_DIR: &str = "SIM_MODELS_DIR";
/// Localization: the matcher of XFeat queries that name none (`mutual-nn`,
/// `lighterglue`, `auto`: LighterGlue where mutual NN finds too few matches).
pub const LOCALIZATION_XFEAT_MATCHER: &str = "SIM_LOCALIZATION_XFEAT_MATCHER";
/// Localization: build a map's retrieval index when its anchors are created
/// (`true`, default) instead of on its first query.
pub const LOCALIZATION_WARM_MAPS: &str = "SIM_LOCALIZATION_WARM_MAPS";

/// Segmentation: the backend used when a request names none.
pub const SEGMENTATION_BACKEND: &str = "SIM_SEGMENTATION_BACKEND";
/// Segmentation: manifest of a user-supplied ONNX segmentation model.
pub const SEGMENTATION_MODEL_MANIFEST: &str = "SIM_SEGMENTATION_MODEL_MANIFEST";
/// Segmentation: largest map mesh asset `Measure` downloads, in bytes.
pub const SEGMENTATION_MAX_MESH_BYTES: &str = "SIM_SEGMENTATION_MAX_MESH_BYTES";

/// Session: NATS JetStream URL for fan-out across replicas (unset: in-process bus).
pub const NATS_URL: &str = "SIM_NATS_URL";
/// Session: first subject token and stream prefix on NATS.
pub const NATS_PREFIX: &str = "SIM_NATS_PREFIX";
/// Session: events kept per session for resuming.
pub const SESSION_REPLAY_LOG: &str = "SIM_SESSION_REPLAY_LOG";
/// Session: events queued per participant before a resync snapshot.
pub const SESSION_OUTBOX_EVENTS: &str = "SIM_SESSION_OUTBOX_EVENTS";
/// Session: seconds an empty session's state and replay log are kept.
pub const SESSION_IDLE_SECS: &str = "SIM_SESSION_IDLE_SECS";
/// Session: least time between two pose batches to one participant, ms.
pub const SESSION_POSE_INTERVAL_MS: &str = "SIM_SESSION_POSE_INTERVAL_MS";

/// All-in-one `sim`: backends called `in-process` or over `grpc`.
pub const BACKEND_CALLS: &str = "SIM_BACKEND_CALLS";

/// Demo: the GrabCut image to segment (default: the first of the data set).
pub const DEMO_GRABCUT_IMAGE: &str = "SIM_DEMO_GRABCUT_IMAGE";
/// Benches: measure wall-clock time instead of thread CPU time.
pub const BENCH_WALL: &str = "SIM_BENCH_WALL";
/// Tests and benches: PostgreSQL URL with the right to create databases.
pub const TEST_ADMIN_URL: &str = "SIM_TEST_ADMIN_URL";
/// Tests: NATS server for the replica tests.
pub const TEST_NATS_URL: &str = "SIM_TEST_NATS_URL";
/// Tests: the `buf` binary for the proto lint.
pub const BUF: &str = "SIM_BUF";

/// simctl: gateway URL (default `http://127.0.0.1:50051`).
pub const ENDPOINT: &str = "SIM_ENDPOINT";
/// simctl: bearer token.
pub const TOKEN: &str = "SIM_TOKEN";
/// simctl: config file (`endpoint = ...`, `token = ...` lines).
pub const CONFIG: &str = "SIM_CONFIG";
/// Tests: tag of the service images tests/tests/images.rs checks and runs
/// (e.g. `0.1.0` for `scripts/images --release`); unset, the tests build
/// `<version>-dev` from the dev binaries.
pub const TEST_IMAGE_TAG: &str = "SIM_TEST_IMAGE_TAG";

/// Gateway: how long a verified token is trusted before the token table is
/// asked again (revocation reaches every replica within this), ms.
pub const TOKEN_CACHE_MS: &str = "SIM_TOKEN_CACHE_MS";
/// Gateway: lifetime of a new token that asks for none, seconds.
pub const TOKEN_DEFAULT_TTL_SECS: &str = "SIM_TOKEN_DEFAULT_TTL_SECS";
/// Gateway: longest lifetime a new token may ask for, seconds.
pub const TOKEN_MAX_TTL_SECS: &str = "SIM_TOKEN_MAX_TTL_SECS";
/// Gateway: failed authentications per source address per minute before
/// further calls from it are refused with RESOURCE_EXHAUSTED.
pub const AUTH_FAILURES_PER_MINUTE: &str = "SIM_AUTH_FAILURES_PER_MINUTE";
