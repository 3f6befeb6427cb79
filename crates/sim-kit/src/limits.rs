//! Status normalisation for over-limit messages.
//!
//! tonic answers a request whose message exceeds `max_decoding_message_size`
//! with `OUT_OF_RANGE`; gRPC's convention (grpc-go, grpc-java) and our API
//! contract is `RESOURCE_EXHAUSTED`. [`ResourceExhaustedLayer`] rewrites that one
//! status on trailers-only responses, which is how tonic reports it for unary
//! and client-streaming calls.

use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};

use http::{HeaderValue, Request, Response};
use tower::{Layer, Service};

const TOO_LARGE: &str = "message length too large";

/// Layer that maps tonic's over-limit `OUT_OF_RANGE` to `RESOURCE_EXHAUSTED`.
#[derive(Debug, Clone, Copy, Default)]
pub struct ResourceExhaustedLayer;

impl<S> Layer<S> for ResourceExhaustedLayer {
    type Service = ResourceExhausted<S>;
    fn layer(&self, inner: S) -> Self::Service {
        ResourceExhausted { inner }
    }
}

/// See [`ResourceExhaustedLayer`].
#[derive(Debug, Clone)]
pub struct ResourceExhausted<S> {
    inner: S,
}

impl<S, B, RB> Service<Request<B>> for ResourceExhausted<S>
where
    S: Service<Request<B>, Response = Response<RB>>,
    S::Future: Send + 'static,
{
    type Response = Response<RB>;
    type Error = S::Error;
    type Future = Pin<Box<dyn Future<Output = Result<Self::Response, Self::Error>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request<B>) -> Self::Future {
        let fut = self.inner.call(req);
        Box::pin(async move {
            let mut resp = fut.await?;
            rewrite(resp.headers_mut());
            Ok(resp)
        })
    }
}

/// Rewrites an over-limit OUT_OF_RANGE status in `headers`, if present.
pub fn rewrite(headers: &mut http::HeaderMap) {
    let is_out_of_range = headers.get("grpc-status").is_some_and(|v| v == "11");
    let too_large = headers
        .get("grpc-message")
        .and_then(|v| v.to_str().ok())
        .is_some_and(|m| m.contains(TOO_LARGE) || m.contains("message%20length%20too%20large"));
    if is_out_of_range && too_large {
        headers.insert("grpc-status", HeaderValue::from_static("8"));
    }
}
