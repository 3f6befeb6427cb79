//! The whole SIM backend in one process: the four backends on loopback ports
//! and the gateway in front of them — the same `build` functions the five
//! container binaries call. By default the gateway hands calls to the
//! backends in process (`--backend-calls in-process`); `grpc` keeps the
//! containers' path, over the backends' loopback listeners. A random internal
//! secret is shared in-process; PostgreSQL is the one external server needed.

use std::net::SocketAddr;

use clap::Parser;
use sim_kit::CancellationToken;
use sim_kit::env;
use sim_kit::principal::Verifier;
use sim_kit::server::{SimServer, bind};
use tokio::task::JoinHandle;

/// Configuration of the all-in-one stack.
#[derive(Debug, Clone, Parser)]
#[command(name = "sim", about = "SIM: all five services in one process")]
pub struct Config {
    #[command(flatten)]
    pub server: sim_kit::ServerArgs,

    /// Gateway address (the one endpoint clients call).
    #[arg(long, env = env::GATEWAY_ADDR, default_value = "127.0.0.1:50051")]
    pub listen: String,

    /// Host the backends bind to; each takes a free port.
    #[arg(long, default_value = "127.0.0.1")]
    pub backend_host: String,

    /// PostgreSQL URL of the map store and token table.
    #[arg(long, env = env::DATABASE_URL, default_value = "postgres://sim:sim@127.0.0.1:5432/sim")]
    pub database_url: String,

    /// Maximum pooled database connections.
    #[arg(long, env = env::DATABASE_MAX_CONNECTIONS, default_value_t = 16)]
    pub database_max_connections: u32,

    /// Object store directory for large assets.
    #[arg(long, env = env::OBJECT_STORE, default_value = "./target/sim-objects")]
    pub object_store: String,

    /// NATS JetStream URL for the session service's fan-out between replicas;
    /// empty = the in-process bus (this process is the only replica).
    #[arg(long, env = sim_kit::env::NATS_URL, default_value = "")]
    pub nats_url: String,

    /// Bootstrap admin bearer token (empty = none).
    #[arg(long, env = env::BOOTSTRAP_TOKEN, default_value = "", hide_env_values = true)]
    pub bootstrap_token: String,

    /// How the gateway reaches the backends of this process: `in-process`
    /// hands each call to the backend's service stack directly (no second
    /// HTTP/2 hop); `grpc` goes over their loopback listeners, as separate
    /// containers do.
    #[arg(long, env = BACKEND_CALLS, value_enum, default_value_t = BackendCalls::InProcess)]
    pub backend_calls: BackendCalls,
}

/// `SIM_BACKEND_CALLS`: see [`Config::backend_calls`].
pub const BACKEND_CALLS: &str = sim_kit::env::BACKEND_CALLS;

/// How the all-in-one gateway calls its backends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendCalls {
    /// Directly, in process.
    InProcess,
    /// Over gRPC on loopback (the path of separate containers).
    Grpc,
}

/// Start-up errors of the stack.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("server: {0}")]
    Serve(#[from] sim_kit::server::ServeError),
    #[error("store: {0}")]
    Store(#[from] sim_store::Error),
    #[error("gateway: {0}")]
    Gateway(#[from] sim_gateway::Error),
    #[error("session: {0}")]
    Session(#[from] sim_session::Error),
}

/// A running stack.
#[derive(Debug)]
pub struct Stack {
    pub gateway_addr: SocketAddr,
    pub map_store_addr: SocketAddr,
    pub localization_addr: SocketAddr,
    pub segmentation_addr: SocketAddr,
    pub session_addr: SocketAddr,
    /// Secret the gateway signs principals with (tests use it to call backends directly).
    pub internal_secret: Vec<u8>,
    /// Counters of the session service (coalesced and delivered poses, resyncs).
    pub session_stats: std::sync::Arc<sim_session::Stats>,
    shutdown: CancellationToken,
    tasks: Vec<JoinHandle<()>>,
}

fn spawn(
    name: &'static str,
    server: SimServer,
    listener: tokio::net::TcpListener,
    token: CancellationToken,
) -> JoinHandle<()> {
    tokio::spawn(async move {
        if let Err(err) = server.serve(listener, token).await {
            tracing::error!(svc = name, error = %err, "server failed");
        }
    })
}

impl Stack {
    /// Connects to the database, migrates it, and starts all five servers.
    pub async fn start(config: &Config) -> Result<Stack, Error> {
        let secret = if config.server.internal_secret.is_empty() {
            sim_kit::principal::random_secret()
        } else {
            config.server.internal_secret.as_bytes().to_vec()
        };
        let verifier = Verifier::new(secret.clone());
        let objects = sim_store::LocalObjects::open(&config.object_store).await?;
        let store = sim_store::Store::connect_with(
            &config.database_url,
            config.database_max_connections,
            std::sync::Arc::new(objects),
        )
        .await?;
        store.migrate().await?;
        let shutdown = CancellationToken::new();
        let host = &config.backend_host;
        let (ms_l, ms_a) = bind(&format!("{host}:0")).await?;
        let (lo_l, lo_a) = bind(&format!("{host}:0")).await?;
        let (se_l, se_a) = bind(&format!("{host}:0")).await?;
        let (ss_l, ss_a) = bind(&format!("{host}:0")).await?;
        let url = |a: SocketAddr| format!("http://{a}");

        let ms = sim_map_store::build_with_store(store.clone(), verifier.clone(), config.server.serve_options());

        let mut lo_cfg = sim_localization::Config::parse_from(["sim-localization"]);
        lo_cfg.server = config.server.clone();
        lo_cfg.map_store_url = url(ms_a);
        lo_cfg.session_url = url(ss_a);
        let lo = sim_localization::build(&lo_cfg, verifier.clone());

        let mut se_cfg = sim_segmentation::Config::parse_from(["sim-segmentation"]);
        se_cfg.server = config.server.clone();
        se_cfg.map_store_url = url(ms_a);
        let se = sim_segmentation::build(&se_cfg, verifier.clone());

        let mut ss_cfg = sim_session::Config::parse_from(["sim-session"]);
        ss_cfg.server = config.server.clone();
        ss_cfg.map_store_url = url(ms_a);
        ss_cfg.nats_url = config.nats_url.clone();
        let sim_session::Built { server: ss, stats: session_stats } =
            sim_session::build_parts(&ss_cfg, verifier.clone()).await?;

        let mut gw_cfg = sim_gateway::Config::parse_from(["sim-gateway"]);
        gw_cfg.server = config.server.clone();
        gw_cfg.bootstrap_token = config.bootstrap_token.clone();
        gw_cfg.map_store_url = url(ms_a);
        gw_cfg.localization_url = url(lo_a);
        gw_cfg.segmentation_url = url(se_a);
        gw_cfg.session_url = url(ss_a);
        let local = match config.backend_calls {
            BackendCalls::InProcess => sim_gateway::backends::LocalBackends {
                map_store: Some(ms.local_service()),
                localization: Some(lo.local_service()),
                segmentation: Some(se.local_service()),
                session: Some(ss.local_service()),
            },
            BackendCalls::Grpc => sim_gateway::backends::LocalBackends::default(),
        };
        let gw = sim_gateway::build_with(&gw_cfg, store, secret.clone(), &local).await?;
        let (gw_l, gw_a) = bind(&config.listen).await?;

        let tasks = vec![
            spawn("map-store", ms, ms_l, shutdown.clone()),
            spawn("localization", lo, lo_l, shutdown.clone()),
            spawn("segmentation", se, se_l, shutdown.clone()),
            spawn("session", ss, ss_l, shutdown.clone()),
            spawn("gateway", gw, gw_l, shutdown.clone()),
        ];
        tracing::info!(gateway = %gw_a, map_store = %ms_a, localization = %lo_a, segmentation = %se_a, session = %ss_a, "sim stack started");
        Ok(Stack {
            gateway_addr: gw_a,
            map_store_addr: ms_a,
            localization_addr: lo_a,
            segmentation_addr: se_a,
            session_addr: ss_a,
            internal_secret: secret,
            session_stats,
            shutdown,
            tasks,
        })
    }

    /// Requests graceful shutdown of every server and waits for them.
    pub async fn stop(self) {
        self.shutdown.cancel();
        for t in self.tasks {
            let _ = t.await;
        }
    }
}
