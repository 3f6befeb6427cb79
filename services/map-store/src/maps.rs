//! Maps and their assets (chunked upload and download).

use std::pin::Pin;

use futures::Stream;
use sha2::{Digest, Sha256};
use sim_proto::v1 as pb;
use sim_proto::v1::upload_map_asset_request::Payload;
use sim_store::maps::{AssetRow, MapPatch, MapRow, NewAsset, NewMap, asset_name, map_name};
use tokio::io::AsyncReadExt;
use tonic::{Request, Status, Streaming};
use tracing::instrument;

use crate::Svc;
use crate::conv;
use crate::error::{Error, invalid};
use crate::util::{MAX_SHORT_TEXT, enum_value, mask, new_id, page_of, parse, request_id, required_text, text, ts};

/// Size of each downloaded chunk.
pub const DOWNLOAD_CHUNK_BYTES: usize = 1024 * 1024;

/// The stream type of `DownloadMapAsset`.
pub type DownloadStream = Pin<Box<dyn Stream<Item = Result<pb::DownloadMapAssetResponse, Status>> + Send>>;

const MAP_FIELDS: &[&str] = &["display_name", "kind", "frame", "bounds"];

fn asset_pb(a: AssetRow) -> pb::MapAsset {
    pb::MapAsset {
        name: asset_name(&a.site_id, &a.map_id, &a.id),
        media_type: a.media_type,
        size_bytes: a.size_bytes,
        sha256: a.sha256,
        create_time: Some(ts(a.create_time)),
    }
}

fn map_pb(m: MapRow) -> pb::Map {
    pb::Map {
        name: map_name(&m.site_id, &m.id),
        display_name: m.display_name,
        kind: m.kind,
        bounds: m.bounds.map(|(min, max)| conv::box3_pb(&m.frame, min, max)),
        frame: m.frame,
        assets: m.assets.into_iter().map(asset_pb).collect(),
        create_time: Some(ts(m.create_time)),
        update_time: Some(ts(m.update_time)),
        version: m.version,
    }
}

/// Bounds, whose frame (if named) must be the map's frame.
/// `(min, max)` of a box.
type Bounds = ([f64; 3], [f64; 3]);

fn bounds(b: Option<&pb::Box3>, frame: &str) -> Result<Option<Bounds>, Error> {
    let Some(b) = b else { return Ok(None) };
    let (f, min, max) = conv::box3("map.bounds", b)?;
    if !f.is_empty() && f != frame {
        return invalid(format!("map.bounds.frame: {f:?} differs from map.frame {frame:?}"));
    }
    Ok(Some((min, max)))
}

fn sha256_hex(field: &str, s: &str) -> Result<Option<String>, Error> {
    if s.is_empty() {
        return Ok(None);
    }
    if s.len() != 64 || !s.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)) {
        return invalid(format!("{field}: must be 64 lower-case hex characters"));
    }
    Ok(Some(s.to_string()))
}

impl Svc {
    #[instrument(name = "map_store.map.create", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn create_map(&self, req: Request<pb::CreateMapRequest>) -> Result<pb::Map, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let site = parse("parent", &r.parent, &["sites"])?[0];
        p.require_site(site)?;
        let m = r.map.clone().unwrap_or_default();
        let frame = required_text("map.frame", &m.frame, 128)?;
        let new = NewMap {
            display_name: text("map.display_name", &m.display_name, MAX_SHORT_TEXT)?,
            kind: enum_value::<pb::MapKind>("map.kind", m.kind)?,
            bounds: bounds(m.bounds.as_ref(), &frame)?,
            frame,
        };
        let id = new_id("map_id", &r.map_id)?;
        Ok(map_pb(self.store.create_map(site, &id, &new, request_id(&r.request_id)?).await?))
    }

    #[instrument(name = "map_store.map.get", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn get_map(&self, req: Request<pb::GetMapRequest>) -> Result<pb::Map, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "maps"])?;
        p.require_site(ids[0])?;
        Ok(map_pb(self.store.get_map(ids[0], ids[1]).await?))
    }

    #[instrument(name = "map_store.map.list", skip_all, fields(parent = %req.get_ref().parent))]
    pub(crate) async fn list_maps(&self, req: Request<pb::ListMapsRequest>) -> Result<pb::ListMapsResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let site = parse("parent", &r.parent, &["sites"])?[0];
        p.require_site(site)?;
        let out = self.store.list_maps(site, &page_of(r)?).await?;
        Ok(pb::ListMapsResponse {
            maps: out.items.into_iter().map(map_pb).collect(),
            next_page_token: out.next_page_token,
        })
    }

    #[instrument(name = "map_store.map.update", skip_all)]
    pub(crate) async fn update_map(&self, req: Request<pb::UpdateMapRequest>) -> Result<pb::Map, Error> {
        let p = self.verifier.principal(&req)?;
        let r = req.get_ref();
        let Some(m) = &r.map else { return invalid("map: required") };
        let ids = parse("map.name", &m.name, &["sites", "maps"])?;
        p.require_site(ids[0])?;
        let mk = mask(r.update_mask.as_ref(), MAP_FIELDS)?;
        let frame = if mk.contains("frame") { Some(required_text("map.frame", &m.frame, 128)?) } else { None };
        let bounds_frame = match &frame {
            Some(f) => f.clone(),
            None if mk.contains("bounds") => self.store.get_map(ids[0], ids[1]).await?.frame,
            None => String::new(),
        };
        let patch = MapPatch {
            display_name: mk
                .contains("display_name")
                .then(|| text("map.display_name", &m.display_name, MAX_SHORT_TEXT))
                .transpose()?,
            kind: mk.contains("kind").then(|| enum_value::<pb::MapKind>("map.kind", m.kind)).transpose()?,
            bounds: mk.contains("bounds").then(|| bounds(m.bounds.as_ref(), &bounds_frame)).transpose()?,
            frame,
        };
        Ok(map_pb(self.store.update_map(ids[0], ids[1], &patch, m.version).await?))
    }

    #[instrument(name = "map_store.map.delete", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn delete_map(&self, req: Request<pb::DeleteMapRequest>) -> Result<pb::DeleteMapResponse, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "maps"])?;
        p.require_site(ids[0])?;
        self.store.delete_map(ids[0], ids[1], req.get_ref().version).await?;
        Ok(pb::DeleteMapResponse {})
    }

    /// Receives metadata then chunks; bytes are committed to the object store
    /// (fsynced) and verified before the metadata row is inserted.
    #[instrument(name = "map_store.asset.upload", skip_all, fields(parent = tracing::field::Empty, size_bytes = tracing::field::Empty))]
    pub(crate) async fn upload_map_asset(
        &self,
        req: Request<Streaming<pb::UploadMapAssetRequest>>,
    ) -> Result<pb::MapAsset, Error> {
        let p = self.verifier.principal(&req)?;
        let mut stream = req.into_inner();
        let first = stream.message().await?.ok_or_else(|| Error::Invalid("upload: empty stream".into()))?;
        let Some(Payload::Metadata(meta)) = first.payload else {
            return invalid("upload: the first message must carry metadata");
        };
        let span = tracing::Span::current();
        span.record("parent", meta.parent.as_str());
        span.record("size_bytes", meta.size_bytes);
        let ids = parse("metadata.parent", &meta.parent, &["sites", "maps"])?;
        let (site, map) = (ids[0].to_string(), ids[1].to_string());
        p.require_site(&site)?;
        let id = new_id("metadata.asset_id", &meta.asset_id)?;
        let media_type = text("metadata.media_type", &meta.media_type, MAX_SHORT_TEXT)?;
        if meta.size_bytes < 0 {
            return invalid("metadata.size_bytes: must not be negative");
        }
        let expected_sha = sha256_hex("metadata.sha256", &meta.sha256)?;
        let rid = request_id(&meta.request_id)?.map(str::to_string);
        self.store.get_map(&site, &map).await?;

        let key = format!("sites/{site}/maps/{map}/assets/{id}/{}", uuid::Uuid::new_v4().simple());
        let mut writer = self.store.objects.writer(&key).await?;
        let mut hasher = Sha256::new();
        let mut total: i64 = 0;
        while let Some(msg) = stream.message().await? {
            match msg.payload {
                Some(Payload::Chunk(bytes)) => {
                    total = total.saturating_add(i64::try_from(bytes.len()).unwrap_or(i64::MAX));
                    if total > meta.size_bytes {
                        writer.abort().await;
                        return invalid(format!("upload: more bytes than metadata.size_bytes ({})", meta.size_bytes));
                    }
                    hasher.update(&bytes);
                    writer.write(&bytes).await?;
                }
                Some(Payload::Metadata(_)) => {
                    writer.abort().await;
                    return invalid("upload: metadata may only be sent in the first message");
                }
                None => {}
            }
        }
        if total != meta.size_bytes {
            writer.abort().await;
            return invalid(format!("upload: received {total} bytes, metadata.size_bytes says {}", meta.size_bytes));
        }
        let digest = hex::encode(hasher.finalize());
        if let Some(want) = &expected_sha
            && *want != digest
        {
            writer.abort().await;
            return invalid(format!("metadata.sha256: checksum mismatch (received bytes hash to {digest})"));
        }
        writer.commit().await?;
        let new = NewAsset { media_type, size_bytes: total, sha256: digest, object_key: key.clone() };
        match self.store.create_asset(&site, &map, &id, &new, rid.as_deref()).await {
            Ok((row, created)) => {
                if !created {
                    self.store.objects.delete(&key).await.ok();
                }
                Ok(asset_pb(row))
            }
            Err(e) => {
                self.store.objects.delete(&key).await.ok();
                Err(e.into())
            }
        }
    }

    #[instrument(name = "map_store.asset.download", skip_all, fields(name = %req.get_ref().name))]
    pub(crate) async fn download_map_asset(
        &self,
        req: Request<pb::DownloadMapAssetRequest>,
    ) -> Result<DownloadStream, Error> {
        let p = self.verifier.principal(&req)?;
        let ids = parse("name", &req.get_ref().name, &["sites", "maps", "assets"])?;
        p.require_site(ids[0])?;
        let asset = self.store.get_asset(ids[0], ids[1], ids[2]).await?;
        let reader = self.store.objects.reader(&asset.object_key).await?;
        let stream = futures::stream::try_unfold(reader, |mut reader| async move {
            let mut buf = Vec::with_capacity(DOWNLOAD_CHUNK_BYTES);
            while buf.len() < DOWNLOAD_CHUNK_BYTES {
                let n =
                    (&mut reader).take((DOWNLOAD_CHUNK_BYTES - buf.len()) as u64).read_to_end(&mut buf).await.map_err(
                        |e| {
                            tracing::error!(error = %e, "map_store.asset.read_failed");
                            Status::internal("failed to read asset")
                        },
                    )?;
                if n == 0 {
                    break;
                }
            }
            if buf.is_empty() { Ok(None) } else { Ok(Some((pb::DownloadMapAssetResponse { chunk: buf }, reader))) }
        });
        Ok(Box::pin(stream))
    }
}
