//! The gateway connection: one channel, every call with `authorization:
//! Bearer <token>`.

use sim_proto::v1::admin_service_client::AdminServiceClient;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use tonic::metadata::MetadataValue;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Channel, Endpoint};

use crate::config::Settings;
use crate::exit::CliError;

/// Adds the bearer token to every request.
#[derive(Clone)]
pub struct Bearer(Option<MetadataValue<tonic::metadata::Ascii>>);

impl tonic::service::Interceptor for Bearer {
    fn call(&mut self, mut r: tonic::Request<()>) -> Result<tonic::Request<()>, tonic::Status> {
        if let Some(v) = &self.0 {
            r.metadata_mut().insert("authorization", v.clone());
        }
        Ok(r)
    }
}

pub type MapStore = MapStoreServiceClient<InterceptedService<Channel, Bearer>>;
pub type Admin = AdminServiceClient<InterceptedService<Channel, Bearer>>;

/// Largest message simctl accepts (a page of annotations, a comparison).
const MAX_MESSAGE_BYTES: usize = 64 * 1024 * 1024;

/// Clients of the gateway of `s`.
pub struct Clients {
    pub map_store: MapStore,
    pub admin: Admin,
}

pub async fn connect(s: &Settings) -> Result<Clients, CliError> {
    let token = match &s.token {
        Some(t) => Some(
            MetadataValue::try_from(format!("Bearer {t}"))
                .map_err(|_| CliError::Usage("token: not a valid header value".into()))?,
        ),
        None => {
            return Err(CliError::Usage(
                "no token: pass --token, set SIM_TOKEN or add `token = ...` to the config file".into(),
            ));
        }
    };
    let endpoint = Endpoint::from_shared(s.endpoint.clone())
        .map_err(|e| CliError::Usage(format!("endpoint {:?}: {e}", s.endpoint)))?
        .connect_timeout(std::time::Duration::from_secs(10));
    let channel = endpoint.connect().await.map_err(|e| CliError::Connect(format!("{}: {e}", s.endpoint)))?;
    let bearer = Bearer(token);
    Ok(Clients {
        map_store: MapStoreServiceClient::with_interceptor(channel.clone(), bearer.clone())
            .max_decoding_message_size(MAX_MESSAGE_BYTES)
            .max_encoding_message_size(MAX_MESSAGE_BYTES),
        admin: AdminServiceClient::with_interceptor(channel, bearer),
    })
}
