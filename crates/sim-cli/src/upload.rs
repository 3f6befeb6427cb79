//! `maps upload`: a file streamed as a map asset with a progress bar.
//!
//! Resumable by being idempotent: the request id is derived from the map,
//! asset id and the file's SHA-256, so a retry (automatic after UNAVAILABLE,
//! or the same command run again after a failure) can never store a second
//! copy; an asset already stored with the same bytes is not sent again. The
//! server keeps no partial uploads, so an interrupted transfer restarts from
//! byte 0.

use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};
use sha2::{Digest, Sha256};
use sim_proto::v1 as pb;
use sim_proto::v1::upload_map_asset_request::Payload;
use tokio::io::AsyncReadExt;

use crate::client::MapStore;
use crate::exit::CliError;

const CHUNK: usize = 1024 * 1024;
const ATTEMPTS: usize = 3;

/// Media type from a file extension.
fn media_type(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("ply") => "application/vnd.ply",
        Some("glb") => "model/gltf-binary",
        Some("las") => "application/vnd.las",
        Some("laz") => "application/vnd.laszip",
        Some("e57") => "application/vnd.e57",
        Some("png") => "image/png",
        Some("jpg" | "jpeg") => "image/jpeg",
        _ => "application/octet-stream",
    }
}

/// An asset id from the file stem: lower-case `[a-z0-9-]`, at most 63.
fn asset_id(path: &Path) -> String {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("asset");
    let id: String =
        stem.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '-' }).collect();
    let id = id.trim_matches('-');
    if id.is_empty() { "asset".into() } else { id.chars().take(63).collect() }
}

async fn sha256_of(path: &Path) -> Result<(String, u64), CliError> {
    let mut f = tokio::fs::File::open(path).await.map_err(|e| CliError::Local(format!("{}: {e}", path.display())))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; CHUNK];
    let mut size = 0u64;
    loop {
        let n = f.read(&mut buf).await?;
        if n == 0 {
            break;
        }
        size += n as u64;
        h.update(&buf[..n]);
    }
    Ok((hex::encode(h.finalize()), size))
}

async fn send(
    c: &mut MapStore,
    path: &Path,
    meta: pb::MapAssetMetadata,
    bar: &ProgressBar,
) -> Result<pb::MapAsset, CliError> {
    let f = tokio::fs::File::open(path).await?;
    bar.set_position(0);
    let bar2 = bar.clone();
    let chunks = futures::stream::unfold(Some(f), move |f| {
        let bar = bar2.clone();
        async move {
            let mut f = f?;
            let mut buf = vec![0u8; CHUNK];
            let n = f.read(&mut buf).await.ok()?;
            if n == 0 {
                return None;
            }
            buf.truncate(n);
            bar.inc(n as u64);
            Some((pb::UploadMapAssetRequest { payload: Some(Payload::Chunk(buf)) }, Some(f)))
        }
    });
    let first = pb::UploadMapAssetRequest { payload: Some(Payload::Metadata(meta)) };
    let stream = futures::StreamExt::chain(futures::stream::iter([first]), chunks);
    Ok(c.upload_map_asset(stream).await?.into_inner())
}

/// Uploads `path` to `map`; `Ok((asset, sent))`, `sent` false when the
/// same bytes were already stored.
pub async fn upload(
    c: &mut MapStore,
    map: &str,
    path: &Path,
    id: Option<String>,
    media: Option<String>,
    quiet: bool,
) -> Result<(pb::MapAsset, bool), CliError> {
    let id = id.unwrap_or_else(|| asset_id(path));
    let (sha256, size) = sha256_of(path).await?;
    let stored = c.get_map(pb::GetMapRequest { name: map.into() }).await?.into_inner();
    let name = format!("{map}/assets/{id}");
    if let Some(a) = stored.assets.iter().find(|a| a.name == name) {
        if a.sha256 == sha256 {
            return Ok((a.clone(), false));
        }
        return Err(CliError::Usage(format!("{name} already holds other bytes (sha256 {})", a.sha256)));
    }
    let request_id = format!("simctl-{}", &hex::encode(Sha256::digest(format!("{name}\n{sha256}")))[..32]);
    let meta = pb::MapAssetMetadata {
        parent: map.into(),
        asset_id: id,
        media_type: media.unwrap_or_else(|| media_type(path).into()),
        size_bytes: i64::try_from(size).map_err(|_| CliError::Local("file too large".into()))?,
        sha256,
        request_id,
    };
    let bar = if quiet { ProgressBar::hidden() } else { ProgressBar::new(size) };
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {bytes}/{total_bytes} {bytes_per_sec} eta {eta}")
            .map_err(|e| CliError::Local(e.to_string()))?
            .progress_chars("=> "),
    );
    bar.set_message(path.file_name().and_then(|n| n.to_str()).unwrap_or("upload").to_string());
    let mut attempt = 0;
    loop {
        attempt += 1;
        match send(c, path, meta.clone(), &bar).await {
            Ok(a) => {
                bar.finish();
                return Ok((a, true));
            }
            Err(CliError::Status(s)) if s.code() == tonic::Code::Unavailable && attempt < ATTEMPTS => {
                bar.println(format!("upload interrupted ({}), retrying", s.message()));
                tokio::time::sleep(std::time::Duration::from_millis(500 * attempt as u64)).await;
            }
            Err(e) => {
                bar.abandon();
                return Err(e);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_and_types_from_the_file_name() {
        assert_eq!(asset_id(Path::new("/x/Bridge Scan_01.PLY")), "bridge-scan-01");
        assert_eq!(media_type(Path::new("a.ply")), "application/vnd.ply");
        assert_eq!(media_type(Path::new("a.bin")), "application/octet-stream");
    }
}
