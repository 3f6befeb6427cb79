//! Every SIM server is built the same way: the API services, gRPC health
//! (`grpc.health.v1`) and reflection (`grpc.reflection.v1`), behind one commented
//! tower stack, with graceful shutdown (after Qdrant's `src/tonic/mod.rs`).

use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use http::{Request, Response};
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio_util::sync::CancellationToken;
use tonic::body::Body;
use tonic::server::NamedService;
use tonic::service::RoutesBuilder;
use tonic_health::ServingStatus;
use tower::Service;
use tower::util::BoxCloneSyncService;

use crate::limits::ResourceExhaustedLayer;

/// Limits and timings of the server stack.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// Deadline of one request (a shorter client `grpc-timeout` wins).
    pub request_timeout: Duration,
    /// Requests in flight across all connections before callers queue.
    pub concurrency_limit: usize,
    /// Largest decoded message; larger ones get `RESOURCE_EXHAUSTED`.
    pub max_message_bytes: usize,
    /// How long in-flight calls may finish after shutdown is requested.
    pub shutdown_grace: Duration,
}

impl Default for ServeOptions {
    fn default() -> Self {
        crate::config::ServerArgs::default().serve_options()
    }
}

/// Errors of the server stack itself.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("failed to build reflection service: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
    #[error("transport error: {0}")]
    Transport(#[from] tonic::transport::Error),
    #[error("failed to bind {addr}: {source}")]
    Bind { addr: String, source: std::io::Error },
}

/// A SIM gRPC server under construction.
#[derive(Debug)]
pub struct SimServer {
    name: &'static str,
    options: ServeOptions,
    routes: RoutesBuilder,
    /// Services reported SERVING while the server runs.
    services: Vec<&'static str>,
    health: tonic_health::server::HealthReporter,
    health_svc: HealthSvc,
    /// Permits of the concurrency limit, shared by the listener and every
    /// [`SimServer::local_service`].
    limit: Arc<Semaphore>,
}

/// A server's API services as one in-process tower service: the same layer
/// stack as the listener, without HTTP/2 or a socket (see
/// [`SimServer::local_service`]).
pub type LocalService = BoxCloneSyncService<Request<Body>, Response<Body>, Infallible>;

/// Span of one RPC, named after the service family, the method path a field.
#[derive(Debug, Clone, Copy)]
pub struct RpcSpan(&'static str);

impl<B> tower_http::trace::MakeSpan<B> for RpcSpan {
    fn make_span(&mut self, req: &Request<B>) -> tracing::Span {
        tracing::info_span!("sim.server.rpc", svc = self.0, method = %req.uri().path())
    }
}

type Layers = tower::ServiceBuilder<
    tower::layer::util::Stack<
        tower::limit::GlobalConcurrencyLimitLayer,
        tower::layer::util::Stack<
            ResourceExhaustedLayer,
            tower::layer::util::Stack<
                tower_http::trace::TraceLayer<
                    tower_http::classify::SharedClassifier<tower_http::classify::GrpcErrorsAsFailures>,
                    RpcSpan,
                >,
                tower::layer::util::Identity,
            >,
        >,
    >,
>;

/// The layer stack of every server, outermost first.
fn layers(name: &'static str, limit: Arc<Semaphore>) -> Layers {
    tower::ServiceBuilder::new()
        // 1. one span per RPC, named after the service family, with the method
        //    path as a field; status and latency are logged on completion.
        //    Only server faults count as failures (logged at ERROR); a client's
        //    mistake is logged at INFO by `service_error::into_status`.
        .layer(
            tower_http::trace::TraceLayer::new(tower_http::classify::SharedClassifier::new(classifier()))
                .make_span_with(RpcSpan(name)),
        )
        // 2. over-limit messages: tonic says OUT_OF_RANGE, the API says
        //    RESOURCE_EXHAUSTED.
        .layer(ResourceExhaustedLayer)
        // 3. a global bound on requests in flight, so overload queues at the
        //    edge instead of exhausting memory or database connections.
        .layer(tower::limit::GlobalConcurrencyLimitLayer::with_semaphore(limit))
}

/// gRPC codes that are the client's doing: not failures of the server.
pub const CLIENT_CODES: [tower_http::classify::GrpcCode; 11] = {
    use tower_http::classify::GrpcCode as G;
    [
        G::Cancelled,
        G::InvalidArgument,
        G::NotFound,
        G::AlreadyExists,
        G::PermissionDenied,
        G::ResourceExhausted,
        G::FailedPrecondition,
        G::Aborted,
        G::OutOfRange,
        G::Unimplemented,
        G::Unauthenticated,
    ]
};

/// The trace layer's classifier: failures are the server's faults only
/// (UNKNOWN, DEADLINE_EXCEEDED, INTERNAL, UNAVAILABLE, DATA_LOSS).
fn classifier() -> tower_http::classify::GrpcErrorsAsFailures {
    CLIENT_CODES.into_iter().fold(tower_http::classify::GrpcErrorsAsFailures::new(), |c, code| c.with_success(code))
}

type HealthSvc = tonic_health::pb::health_server::HealthServer<tonic_health::server::HealthService>;

impl SimServer {
    /// A server for the service family `name` (used in spans and logs).
    pub fn new(name: &'static str, options: ServeOptions) -> Self {
        let health = tonic_health::server::HealthReporter::new();
        let health_svc = tonic_health::pb::health_server::HealthServer::new(
            tonic_health::server::HealthService::from_health_reporter(health.clone()),
        );
        let limit = Arc::new(Semaphore::new(options.concurrency_limit));
        Self { name, options, routes: RoutesBuilder::default(), services: Vec::new(), health, health_svc, limit }
    }

    /// The API services added so far as one in-process service, behind the
    /// same layers (span, status rewrite, the shared concurrency limit) as
    /// the listener. For a caller in the same process (the all-in-one `sim`
    /// binary's gateway): no HTTP/2 framing, no socket, no copy. Not covered:
    /// the listener's request timeout and `grpc-timeout` (the caller's own
    /// server applies both to the whole call) and health/reflection (served
    /// by the listener).
    pub fn local_service(&self) -> LocalService {
        let routes = self.routes.clone().routes();
        let svc = layers(self.name, self.limit.clone()).service(routes);
        BoxCloneSyncService::new(tower::ServiceExt::<Request<Body>>::map_response(svc, |r: Response<_>| {
            r.map(Body::new)
        }))
    }

    /// The health reporter, for servers that report other services' status
    /// (the gateway reports each backend's).
    pub fn health_reporter(&self) -> tonic_health::server::HealthReporter {
        self.health.clone()
    }

    /// The options the server runs with (services read `max_message_bytes`).
    pub fn options(&self) -> &ServeOptions {
        &self.options
    }

    /// Adds one API service; it is reported SERVING by the health service.
    pub fn add_service<S>(mut self, svc: S) -> Self
    where
        S: Service<Request<Body>, Response = Response<Body>, Error = Infallible>
            + NamedService
            + Clone
            + Send
            + Sync
            + 'static,
        S::Future: Send + 'static,
    {
        self.services.push(S::NAME);
        self.routes.add_service(svc);
        self
    }

    /// Adds a service whose health is reported by the caller through
    /// [`SimServer::health_reporter`] instead of being SERVING by default.
    pub fn add_unreported_service<S>(mut self, svc: S) -> Self
    where
        S: Service<Request<Body>, Response = Response<Body>, Error = Infallible>
            + NamedService
            + Clone
            + Send
            + Sync
            + 'static,
        S::Future: Send + 'static,
    {
        self.routes.add_service(svc);
        self
    }

    /// Serves on `listener` until `shutdown` is cancelled, then drains in-flight
    /// calls for at most the grace period.
    pub async fn serve(self, listener: TcpListener, shutdown: CancellationToken) -> Result<(), ServeError> {
        let name = self.name;
        let addr = listener.local_addr().ok();
        let (health, health_svc) = (self.health, self.health_svc);
        health.set_service_status("", ServingStatus::Serving).await;
        for svc in &self.services {
            health.set_service_status(*svc, ServingStatus::Serving).await;
        }
        let reflection = tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(sim_proto::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
            .build_v1()?;
        let mut routes = self.routes;
        routes.add_service(health_svc).add_service(reflection);

        let opts = &self.options;
        let stack = layers(name, self.limit.clone());

        let server = tonic::transport::Server::builder()
            // 4. per-request deadline (tonic also honours a shorter grpc-timeout).
            .timeout(opts.request_timeout)
            // 5. HTTP/2 keepalive so dead peers (headsets leaving Wi-Fi) are noticed.
            .http2_keepalive_interval(Some(Duration::from_secs(20)))
            .http2_keepalive_timeout(Some(Duration::from_secs(10)))
            .tcp_nodelay(true)
            .layer(stack)
            .add_routes(routes.routes());

        tracing::info!(svc = name, addr = ?addr, services = ?self.services, "server listening");
        let grace = opts.shutdown_grace;
        let drain = shutdown.clone();
        let health_on_stop = health.clone();
        let services = self.services.clone();
        let serve = server.serve_with_incoming_shutdown(incoming(listener), async move {
            drain.cancelled().await;
            for svc in &services {
                health_on_stop.set_service_status(*svc, ServingStatus::NotServing).await;
            }
            tracing::info!(svc = name, "shutdown requested, draining");
        });
        tokio::pin!(serve);
        tokio::select! {
            res = &mut serve => res?,
            _ = async { shutdown.cancelled().await; tokio::time::sleep(grace).await } => {
                tracing::warn!(svc = name, grace_secs = grace.as_secs(), "grace period over, closing");
            }
        }
        tracing::info!(svc = name, "server stopped");
        Ok(())
    }
}

/// Binds `addr` (port 0 picks a free port).
pub async fn bind(addr: &str) -> Result<(TcpListener, SocketAddr), ServeError> {
    let listener =
        TcpListener::bind(addr).await.map_err(|source| ServeError::Bind { addr: addr.to_string(), source })?;
    let local = listener.local_addr().map_err(|source| ServeError::Bind { addr: addr.to_string(), source })?;
    Ok((listener, local))
}

/// Convenience: serve `server` on `listener` (see [`SimServer::serve`]).
pub async fn serve(server: SimServer, listener: TcpListener, shutdown: CancellationToken) -> Result<(), ServeError> {
    server.serve(listener, shutdown).await
}

/// A token cancelled on SIGINT or SIGTERM.
pub fn shutdown_on_signal() -> CancellationToken {
    let token = CancellationToken::new();
    let t = token.clone();
    tokio::spawn(async move {
        let ctrl_c = tokio::signal::ctrl_c();
        #[cfg(unix)]
        {
            let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(err) => {
                    tracing::error!(error = %err, "cannot install SIGTERM handler");
                    let _ = ctrl_c.await;
                    t.cancel();
                    return;
                }
            };
            tokio::select! {
                _ = ctrl_c => {},
                _ = term.recv() => {},
            }
        }
        #[cfg(not(unix))]
        {
            let _ = ctrl_c.await;
        }
        tracing::info!("signal received");
        t.cancel();
    });
    token
}

/// Accepted connections with TCP_NODELAY (small gRPC messages such as poses
/// must not wait for Nagle / delayed ACKs) and TCP keepalive. The builder's
/// `tcp_nodelay` applies only to listeners tonic binds itself.
fn incoming(listener: tokio::net::TcpListener) -> tonic::transport::server::TcpIncoming {
    tonic::transport::server::TcpIncoming::from(listener)
        .with_nodelay(Some(true))
        .with_keepalive(Some(Duration::from_secs(60)))
}

#[cfg(test)]
mod tests {
    use tower_http::classify::{ClassifiedResponse, ClassifyResponse as _};

    fn failed(code: i32) -> bool {
        let mut resp = http::Response::new(());
        resp.headers_mut().insert("grpc-status", code.to_string().parse().expect("ascii"));
        matches!(super::classifier().classify_response(&resp), ClassifiedResponse::Ready(Err(_)))
    }

    #[test]
    fn only_server_faults_are_failures() {
        // Issue 13, finding 9: every client error was logged at ERROR.
        for client in [tonic::Code::InvalidArgument, tonic::Code::Unauthenticated, tonic::Code::NotFound] {
            assert!(!failed(client as i32), "{client:?}");
        }
        for fault in [tonic::Code::Internal, tonic::Code::Unavailable, tonic::Code::Unknown] {
            assert!(failed(fault as i32), "{fault:?}");
        }
    }
}
