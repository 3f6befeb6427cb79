//! A transparent gRPC proxy by service path.
//!
//! `Proxy<B>` is registered under the backend's service name, so tonic's router
//! sends every `/{B::NAME}/*` call to it. It authenticates the caller, checks
//! the role against the method, replaces the caller's credentials with the
//! signed principal, and forwards the HTTP/2 request and its streaming body as
//! is; the backend's response (headers, streamed messages, trailers) comes
//! back unchanged. Unary, client-, server- and bidi-streaming calls all work.

use std::convert::Infallible;
use std::future::Future;
use std::marker::PhantomData;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};

use http::{Request, Response};
use sim_kit::principal::{INTERNAL_HEADER, PRINCIPAL_HEADER, SIGNATURE_HEADER};
use tonic::Status;
use tonic::body::Body;
use tonic::server::NamedService;
use tower::{Service, ServiceExt};

use crate::auth::Authenticator;
use crate::backends::Upstream;
use crate::error::Error;
use tonic::transport::server::TcpConnectInfo;

/// A backend service family routed by the gateway.
pub trait Backend: Send + Sync + 'static {
    /// Fully qualified gRPC service name.
    const NAME: &'static str;
}

macro_rules! backend {
    ($ty:ident, $name:expr) => {
        /// A backend service family routed by the gateway.
        #[derive(Debug)]
        pub struct $ty;
        impl Backend for $ty {
            const NAME: &'static str = $name;
        }
    };
}

backend!(MapStore, sim_proto::service_names::MAP_STORE);
backend!(Localization, sim_proto::service_names::LOCALIZATION);
backend!(Segmentation, sim_proto::service_names::SEGMENTATION);
backend!(Session, sim_proto::service_names::SESSION);

/// The proxy for backend `B`.
pub struct Proxy<B> {
    upstream: Upstream,
    auth: Arc<Authenticator>,
    _backend: PhantomData<fn() -> B>,
}

impl<B> std::fmt::Debug for Proxy<B> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Proxy").finish_non_exhaustive()
    }
}

impl<B> Clone for Proxy<B> {
    fn clone(&self) -> Self {
        Self { upstream: self.upstream.clone(), auth: self.auth.clone(), _backend: PhantomData }
    }
}

impl<B: Backend> Proxy<B> {
    pub fn new(upstream: Upstream, auth: Arc<Authenticator>) -> Self {
        Self { upstream, auth, _backend: PhantomData }
    }
}

impl<B: Backend> NamedService for Proxy<B> {
    const NAME: &'static str = B::NAME;
}

impl<B: Backend> Service<Request<Body>> for Proxy<B> {
    type Response = Response<Body>;
    type Error = Infallible;
    type Future = Pin<Box<dyn Future<Output = Result<Response<Body>, Infallible>> + Send>>;

    fn poll_ready(&mut self, _cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        Poll::Ready(Ok(()))
    }

    fn call(&mut self, mut req: Request<Body>) -> Self::Future {
        let upstream = self.upstream.clone();
        let auth = self.auth.clone();
        Box::pin(async move {
            let method = req.uri().path().rsplit('/').next().unwrap_or_default().to_string();
            let bearer = req.headers().get(http::header::AUTHORIZATION).and_then(|v| v.to_str().ok());
            let source = req.extensions().get::<TcpConnectInfo>().and_then(|c| c.remote_addr()).map(|a| a.ip());
            let verified = match auth.authenticate_from(bearer, source).await {
                Ok(v) => v,
                Err(e) => return Ok(Status::from(e).into_http()),
            };
            let principal = &verified.principal;
            // The one policy (sim_kit::policy): unknown non-read methods and
            // internal methods are denied to every token.
            if !sim_kit::policy::allows(principal.role, B::NAME, &method) {
                tracing::info!(subject = %principal.subject, role = principal.role.as_str(), service = B::NAME, method = %method, "call denied by role");
                let denied = Error::RoleDenied { role: principal.role.as_str(), service: B::NAME, method };
                return Ok(Status::from(denied).into_http());
            }
            // Never forward client-supplied identity or credentials.
            let headers = req.headers_mut();
            headers.remove(PRINCIPAL_HEADER);
            headers.remove(SIGNATURE_HEADER);
            headers.remove(INTERNAL_HEADER);
            headers.remove(http::header::AUTHORIZATION);
            principal.sign_into(auth.secret(), headers);

            // The call ends when its token does (revoked or expired): the
            // response gets UNAUTHENTICATED and the request is cut.
            let (req, watched) = {
                let (parts, body) = req.into_parts();
                let (cut, watched) = crate::watch::watch(body, auth.clone(), verified.clone());
                (Request::from_parts(parts, Body::new(cut)), watched)
            };
            let watch = |resp: Response<Body>| resp.map(|b| Body::new(watched(b)));
            let mut channel = match upstream {
                Upstream::Remote(pool) => pool.pick(),
                Upstream::Local(svc) => return svc.oneshot(req).await.map(watch),
            };
            let ready = match channel.ready().await {
                Ok(c) => c,
                Err(err) => return Ok(unavailable::<B>(&err)),
            };
            match ready.call(req).await {
                Ok(resp) => Ok(watch(resp)),
                Err(err) => Ok(unavailable::<B>(&err)),
            }
        })
    }
}

fn unavailable<B: Backend>(err: &tonic::transport::Error) -> Response<Body> {
    Status::from(Error::BackendUnavailable { service: B::NAME, error: err.to_string() }).into_http()
}
