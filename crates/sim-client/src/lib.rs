//! The map store as every other SIM process calls it.
//!
//! # Identity forwarding: re-sign, never copy
//!
//! A backend acts for its caller: every map store call carries the caller's
//! identity, so the map store authorizes it exactly as if the caller had
//! called it directly (site checks, roles). The identity travels as the
//! gateway's signed principal (`x-sim-principal` + HMAC). [`MapStoreClient`]
//! takes the principal the backend has already *verified* and signs it again
//! with the shared internal secret for each call, rather than copying the
//! incoming headers: a signature is only accepted within its replay window
//! (five minutes), and a session stream or a slow upload outlives it. The
//! identity itself (subject, role, sites) is never changed, so re-signing
//! grants nothing the caller did not have.
//!
//! # Limits and paging
//!
//! Message limits come from the process's configuration
//! ([`sim_kit::ServerArgs::max_message_bytes`]), never a constant here.
//! [`list_all`] reads every page of a List call up to a page budget and says
//! whether it was cut.

use std::future::Future;

use sim_kit::principal::{PRINCIPAL_HEADER, Principal, SIGNATURE_HEADER};
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::Request;
use tonic::metadata::{MetadataMap, MetadataValue};
use tonic::service::Interceptor;
use tonic::transport::{Channel, Endpoint};

/// Why a client could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The configured URL is not a valid endpoint.
    #[error("invalid map store url {url:?}: {message}")]
    Url { url: String, message: String },
}

/// The shared internal secret with which verified principals are re-signed.
#[derive(Clone)]
pub struct Secret(std::sync::Arc<[u8]>);

impl Secret {
    /// Wraps the secret bytes.
    pub fn new(bytes: impl Into<Vec<u8>>) -> Self {
        Self(bytes.into().into())
    }

    /// The secret bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.0
    }
}

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Secret(..)")
    }
}

/// Writes `principal`, freshly signed with `secret`, into `metadata`.
pub fn sign(principal: &Principal, secret: &[u8], metadata: &mut MetadataMap) {
    let mut headers = http::HeaderMap::new();
    principal.sign_into(secret, &mut headers);
    for key in [PRINCIPAL_HEADER, SIGNATURE_HEADER] {
        if let Some(v) = headers.get(key).and_then(|v| MetadataValue::try_from(v.as_bytes()).ok()) {
            metadata.insert(key, v);
        }
    }
}

/// A lazily connected map store client that acts for one verified principal
/// per call (see the crate docs for why it re-signs).
#[derive(Debug, Clone)]
pub struct MapStoreClient {
    client: MapStoreServiceClient<Channel>,
    secret: Secret,
}

impl MapStoreClient {
    /// A client of `url`, connected on first use, with the process's message
    /// limit in both directions.
    pub fn connect_lazy(url: &str, secret: Secret, max_message_bytes: usize) -> Result<Self, ClientError> {
        let channel = Endpoint::from_shared(url.to_string())
            .map_err(|e| ClientError::Url { url: url.to_string(), message: e.to_string() })?
            .connect_lazy();
        Ok(Self::from_channel(channel, secret, max_message_bytes))
    }

    /// A client over an existing channel.
    pub fn from_channel(channel: Channel, secret: Secret, max_message_bytes: usize) -> Self {
        let client = MapStoreServiceClient::new(channel)
            .max_decoding_message_size(max_message_bytes)
            .max_encoding_message_size(max_message_bytes);
        Self { client, secret }
    }

    /// `msg` as a request made for `caller`.
    pub fn request<T>(&self, caller: &Principal, msg: T) -> Request<T> {
        let mut req = Request::new(msg);
        sign(caller, self.secret.bytes(), req.metadata_mut());
        req
    }

    /// The generated client (cheap to clone; one HTTP/2 connection).
    pub fn grpc(&self) -> MapStoreServiceClient<Channel> {
        self.client.clone()
    }
}

/// The pages a [`list_all`] read.
#[derive(Debug, Clone, PartialEq)]
pub struct Listed<T> {
    /// Every item of the pages read, in order.
    pub items: Vec<T>,
    /// Whether more pages remained when the page budget ran out.
    pub truncated: bool,
}

/// Reads every page of a List call: `page(token)` returns one page's items and
/// the next page token (empty at the end); at most `max_pages` are read.
pub async fn list_all<T, E, F, Fut>(max_pages: usize, mut page: F) -> Result<Listed<T>, E>
where
    F: FnMut(String) -> Fut,
    Fut: Future<Output = Result<(Vec<T>, String), E>>,
{
    let mut items = Vec::new();
    let mut token = String::new();
    for _ in 0..max_pages {
        let (mut got, next) = page(std::mem::take(&mut token)).await?;
        items.append(&mut got);
        if next.is_empty() {
            return Ok(Listed { items, truncated: false });
        }
        token = next;
    }
    Ok(Listed { items, truncated: true })
}

/// A client-side interceptor that signs a principal into every call, as the
/// gateway does: for the bench and the tests, which call backends directly.
/// `Sign::anonymous()` sends no identity (to test that backends refuse it).
#[derive(Debug, Clone)]
pub struct Sign {
    principal: Option<Principal>,
    secret: Secret,
}

impl Sign {
    /// Signs `principal` with `secret` into every call.
    pub fn new(principal: Principal, secret: &[u8]) -> Self {
        Self { principal: Some(principal), secret: Secret::new(secret) }
    }

    /// Sends no identity.
    pub fn anonymous() -> Self {
        Self { principal: None, secret: Secret::new(Vec::new()) }
    }

    /// Signs `principal` when given, else sends no identity.
    pub fn maybe(principal: Option<Principal>, secret: &[u8]) -> Self {
        Self { principal, secret: Secret::new(secret) }
    }
}

impl Interceptor for Sign {
    fn call(&mut self, mut req: Request<()>) -> Result<Request<()>, tonic::Status> {
        if let Some(p) = &self.principal {
            sign(p, self.secret.bytes(), req.metadata_mut());
        }
        Ok(req)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim_kit::Role;
    use sim_kit::principal::Verifier;

    fn principal() -> Principal {
        Principal { subject: "tokens/t1".into(), role: Role::Inspector, sites: vec!["s1".into()], issued_at: 0 }
    }

    #[test]
    fn a_resigned_principal_verifies_with_the_same_identity() {
        let secret = b"test-secret".to_vec();
        let mut sign = Sign::new(principal(), &secret);
        let req = sign.call(Request::new(())).expect("signs");
        let back = Verifier::new(secret).principal(&req).expect("verifies");
        assert_eq!(
            (back.subject, back.role, back.sites),
            ("tokens/t1".to_string(), Role::Inspector, vec!["s1".into()])
        );
        let mut other = Sign::new(principal(), b"another-secret");
        let forged = other.call(Request::new(())).expect("signs");
        assert!(Verifier::new(b"test-secret".to_vec()).principal(&forged).is_err());
    }

    #[test]
    fn list_all_stops_at_the_last_page_or_the_budget() {
        let pages = |n: usize| {
            move |token: String| {
                let i: usize = token.parse().unwrap_or(0);
                let next = if i + 1 < n { (i + 1).to_string() } else { String::new() };
                std::future::ready(Ok::<_, ()>((vec![i], next)))
            }
        };
        let rt = |f: std::pin::Pin<Box<dyn Future<Output = Result<Listed<usize>, ()>>>>| {
            // A trivially ready future: poll it once.
            let waker = std::task::Waker::noop();
            let mut cx = std::task::Context::from_waker(waker);
            let mut f = f;
            match f.as_mut().poll(&mut cx) {
                std::task::Poll::Ready(r) => r,
                std::task::Poll::Pending => panic!("ready futures only"),
            }
        };
        assert_eq!(rt(Box::pin(list_all(10, pages(3)))), Ok(Listed { items: vec![0, 1, 2], truncated: false }));
        assert_eq!(rt(Box::pin(list_all(2, pages(3)))), Ok(Listed { items: vec![0, 1], truncated: true }));
    }
}
