//! Open calls of a token end when the token does: the response body of every
//! forwarded call re-checks its token every `SIM_TOKEN_CACHE_MS` and ends the
//! call with `UNAUTHENTICATED` (trailers) once it is revoked or expired. The
//! request body is cut at the same moment ([`Cut`]: the backend reads an
//! error), so a session participant leaves and nothing more it sends arrives.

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
    /// Set when the token ended: cuts the request body ([`Cut`]).
    revoked: tokio::sync::watch::Sender<bool>,
}

/// The request body of a watched call: fails with `UNAUTHENTICATED` once its
/// [`Watched`] response ended the call.
pub struct Cut {
    inner: Body,
    revoked: Pin<Box<dyn Future<Output = ()> + Send>>,
    cut: bool,
}

/// The watched response and the cut request of one call.
pub fn watch(request: Body, auth: Arc<Authenticator>, verified: Verified) -> (Cut, impl FnOnce(Body) -> Watched) {
    let (tx, mut rx) = tokio::sync::watch::channel(false);
    let revoked = Box::pin(async move {
        // A response that ended normally drops the sender: never cut then.
        if rx.wait_for(|r| *r).await.is_err() {
            std::future::pending::<()>().await;
        }
    });
    let cut = Cut { inner: request, revoked, cut: false };
    let tick = Box::pin(tokio::time::sleep(auth.recheck_interval()));
    let make = move |inner| Watched { inner, auth, verified, tick, check: None, done: false, revoked: tx };
    (cut, make)
}

impl http_body::Body for Cut {
    type Data = Bytes;
    type Error = Status;

    fn poll_frame(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Result<Frame<Bytes>, Status>>> {
        let this = self.get_mut();
        if this.cut {
            return Poll::Ready(None);
        }
        if this.revoked.as_mut().poll(cx).is_ready() {
            this.cut = true;
            return Poll::Ready(Some(Err(Status::unauthenticated("token revoked or expired"))));
        }
        Pin::new(&mut this.inner).poll_frame(cx)
    }

    fn is_end_stream(&self) -> bool {
        self.cut || self.inner.is_end_stream()
    }
}

impl Watched {
    fn end(&mut self, message: &'static str) -> Poll<Option<Result<Frame<Bytes>, Status>>> {
        self.done = true;
        let _ = self.revoked.send(true);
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
