//! Asset upload (metadata, then chunks) and download (1 MiB chunks).

use std::pin::Pin;

use futures::{Stream, TryStreamExt};
use sim_proto::v1 as pb;
use sim_proto::v1::upload_map_asset_request::Payload;
use sim_store::assets::AssetUpload;
use tokio::io::AsyncReadExt;
use tonic::{Request, Status, Streaming};
use tracing::instrument;

use crate::Svc;
use crate::error::{Error, invalid};
use crate::validate::authorized;
use crate::validate::maps::upload;
use crate::wire::IntoPb;

/// Size of each downloaded chunk.
const DOWNLOAD_CHUNK_BYTES: usize = 1024 * 1024;

/// The stream type of `DownloadMapAsset`.
pub type DownloadStream = Pin<Box<dyn Stream<Item = Result<pb::DownloadMapAssetResponse, Status>> + Send>>;

/// Writes the chunks of `stream` into `up`.
async fn receive(stream: &mut Streaming<pb::UploadMapAssetRequest>, up: &mut AssetUpload) -> Result<(), Error> {
    while let Some(msg) = stream.message().await.map_err(Error::Receive)? {
        match msg.payload {
            Some(Payload::Chunk(bytes)) => up.write(&bytes).await?,
            Some(Payload::Metadata(_)) => return invalid("upload: metadata may only be sent in the first message"),
            None => {}
        }
    }
    Ok(())
}

impl Svc {
    /// Receives metadata then chunks; the bytes are verified (size, checksum)
    /// and committed to the object store (fsynced) before the row is inserted.
    #[instrument(name = "map_store.asset.upload", skip_all, fields(parent = tracing::field::Empty, size_bytes = tracing::field::Empty))]
    pub(crate) async fn upload_map_asset(
        &self,
        r: Request<Streaming<pb::UploadMapAssetRequest>>,
    ) -> Result<pb::MapAsset, Error> {
        let p = self.caller(&r)?;
        let mut stream = r.into_inner();
        let Some(first) = stream.message().await.map_err(Error::Receive)? else {
            return invalid("upload: empty stream");
        };
        let Some(Payload::Metadata(meta)) = first.payload else {
            return invalid("upload: the first message must carry metadata");
        };
        let span = tracing::Span::current();
        span.record("parent", meta.parent.as_str());
        span.record("size_bytes", meta.size_bytes);
        let v = upload(&p, &meta)?;
        let mut up = self.store.upload_asset(&v.name, v.new).await?;
        if let Err(e) = receive(&mut stream, &mut up).await {
            up.abort().await;
            return Err(e);
        }
        Ok(up.finish(v.request_id.as_deref()).await?.into_pb())
    }

    #[instrument(name = "map_store.asset.download", skip_all, fields(name = %r.get_ref().name))]
    pub(crate) async fn download_map_asset(
        &self,
        r: Request<pb::DownloadMapAssetRequest>,
    ) -> Result<DownloadStream, Error> {
        let name = authorized(&self.caller(&r)?, "name", &r.get_ref().name)?;
        let reader = self.store.read_asset(&name).await?;
        let stream = futures::stream::try_unfold(reader, |mut reader| async move {
            let mut buf = Vec::with_capacity(DOWNLOAD_CHUNK_BYTES);
            while buf.len() < DOWNLOAD_CHUNK_BYTES {
                let want = (DOWNLOAD_CHUNK_BYTES - buf.len()) as u64;
                let n = (&mut reader).take(want).read_to_end(&mut buf).await.map_err(Error::ReadAsset)?;
                if n == 0 {
                    break;
                }
            }
            let chunk = (!buf.is_empty()).then_some((pb::DownloadMapAssetResponse { chunk: buf }, reader));
            Ok::<_, Error>(chunk)
        });
        Ok(Box::pin(stream.map_err(Status::from)))
    }
}
