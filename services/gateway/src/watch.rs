//! Open calls of a token end when the token does: the response body of every
//! forwarded call re-checks its token every `SIM_TOKEN_CACHE_MS` and ends the
//! call with `UNAUTHENTICATED` (trailers) once it is revoked or expired. The
//! backend half of the call is dropped with it, so a session participant
//! leaves and its stream stops sending.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};

use bytes::Bytes;
use chrono::Utc;
use http_body::Frame;
use tonic::Status;
use tonic::body::Body;

use crate::auth::{Authenticator, Verified};

/// A response body that ends when its token does (see the module docs).
pub struct Watched {
    inner: Body,
    auth: Arc<Authenticator>,
    verified: Verified,
    tick: Pin<Box<tokio::time::Sleep>>,
    check: Option<Pin<Box<dyn Future<Output = bool> + Send>>>,
    done: bool,
}

impl Watched {
    pub fn new(inner: Body, auth: Arc<Authenticator>, verified: Verified) -> Self {
        let tick = Box::pin(tokio::time::sleep(auth.recheck_interval()));
        Self { inner, auth, verified, tick, check: None, done: false }
    }

    fn end(&mut self, message: &'static str) -> Poll<Option<Result<Frame<Bytes>, Status>>> {
        self.done = true;
        tracing::info!(subject = %self.verified.principal.subject, reason = message, "open call closed");
        let mut trailers = http::HeaderMap::new();
        trailers.insert("grpc-status", http::HeaderValue::from_static("16"));
        trailers.insert("grpc-message", http::HeaderValue::from_static(message));
        Poll::Ready(Some(Ok(Frame::trailers(trailers))))
    }
}

impl http_body::Body for Watched {
    type Data = Bytes;
    type Error = Status;

    fn poll_frame(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Result<Frame<Bytes>, Status>>> {
        let this = self.get_mut();
        if this.done {
            return Poll::Ready(None);
        }
        loop {
            if let Some(check) = this.check.as_mut() {
                match check.as_mut().poll(cx) {
                    Poll::Ready(true) => this.check = None,
                    Poll::Ready(false) => return this.end("token revoked"),
                    Poll::Pending => break,
                }
            }
            if this.tick.as_mut().poll(cx).is_pending() {
                break;
            }
            if this.verified.expire_time.is_some_and(|t| t <= Utc::now()) {
                return this.end("token expired");
            }
            let deadline = tokio::time::Instant::now() + this.auth.recheck_interval();
            this.tick.as_mut().reset(deadline);
            let (auth, hash) = (this.auth.clone(), this.verified.hash.clone());
            this.check = Some(Box::pin(async move { auth.still_valid(&hash).await }));
        }
        match Pin::new(&mut this.inner).poll_frame(cx) {
            Poll::Ready(None) => {
                this.done = true;
                Poll::Ready(None)
            }
            other => other,
        }
    }

    fn is_end_stream(&self) -> bool {
        self.done
    }

    fn size_hint(&self) -> http_body::SizeHint {
        http_body::SizeHint::default()
    }
}
