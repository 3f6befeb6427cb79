//! DownloadInspectionExport: an inspection as a file, streamed. A task
//! writes the file into a [`Sink`] that sends 64 KiB chunks through a
//! channel of [`QUEUED_CHUNKS`]; annotations are read [`PAGE`] at a time
//! (keyset pages), so memory stays bounded whatever the inspection's size:
//! one page of rows plus the queued chunks (BCF also keeps its zip's central
//! directory, ~100 bytes per file; the HTML report at most
//! [`html::MAX_LISTED`] rows).

mod bcf;
mod csv;
pub(crate) mod geo;
mod geojson;
mod html;
mod zip;

use std::pin::Pin;

use futures::Stream;
use sim_proto::v1 as pb;
use sim_store::Store;
use sim_store::annotations::AnnotationRow;
use sim_store::inspections::InspectionRow;
use tokio::sync::mpsc;
use tonic::{Request, Status};
use tracing::instrument;

use crate::Svc;
use crate::error::Error;
use crate::validate::compare as vc;
use geo::Georef;

/// Bytes per streamed message.
const CHUNK_BYTES: usize = 64 * 1024;
/// Chunks queued before the writer waits for the client.
const QUEUED_CHUNKS: usize = 4;
/// Annotations read per query.
pub(crate) const PAGE: i64 = 500;

/// The stream type of `DownloadInspectionExport`.
pub type ExportStream = Pin<Box<dyn Stream<Item = Result<pb::DownloadInspectionExportResponse, Status>> + Send>>;

type Tx = mpsc::Sender<Result<pb::DownloadInspectionExportResponse, Status>>;

/// The client went away: stop writing.
#[derive(Debug)]
pub(crate) struct Closed;

/// Buffers written bytes into chunks; the first chunk names the file.
pub(crate) struct Sink {
    tx: Tx,
    buf: Vec<u8>,
    head: Option<(String, String)>,
    /// Bytes written so far (zip offsets).
    pub(crate) written: u64,
}

impl Sink {
    fn new(tx: Tx, media_type: &str, file_name: String) -> Sink {
        Sink { tx, buf: Vec::with_capacity(CHUNK_BYTES), head: Some((media_type.into(), file_name)), written: 0 }
    }

    /// Appends `bytes`, sending full chunks (waits while the queue is full).
    pub(crate) async fn write(&mut self, bytes: &[u8]) -> Result<(), Closed> {
        self.written += bytes.len() as u64;
        self.buf.extend_from_slice(bytes);
        if self.buf.len() >= CHUNK_BYTES {
            self.flush().await?;
        }
        Ok(())
    }

    /// Sends what is buffered (and the file's head if nothing was sent yet).
    pub(crate) async fn flush(&mut self) -> Result<(), Closed> {
        if self.buf.is_empty() && self.head.is_none() {
            return Ok(());
        }
        let (media_type, file_name) = self.head.take().unwrap_or_default();
        let chunk = std::mem::replace(&mut self.buf, Vec::with_capacity(CHUNK_BYTES));
        let msg = pb::DownloadInspectionExportResponse { media_type, file_name, chunk };
        self.tx.send(Ok(msg)).await.map_err(|_| Closed)
    }
}

/// Why a writer stopped.
pub(crate) enum WriteError {
    Closed,
    Failed(Error),
}

impl From<Closed> for WriteError {
    fn from(_: Closed) -> Self {
        WriteError::Closed
    }
}

impl From<Error> for WriteError {
    fn from(e: Error) -> Self {
        WriteError::Failed(e)
    }
}

impl From<sim_store::Error> for WriteError {
    fn from(e: sim_store::Error) -> Self {
        WriteError::Failed(e.into())
    }
}

/// What every writer reads from.
pub(crate) struct Ctx {
    pub(crate) store: Store,
    pub(crate) inspection: InspectionRow,
    /// The frame of the inspection's map, if it has one.
    pub(crate) frame: Option<String>,
    pub(crate) georef: Option<Georef>,
}

impl Ctx {
    /// The inspection's annotations, a page at a time.
    pub(crate) fn pages(&self) -> Pages<'_> {
        Pages { ctx: self, after: None, done: false }
    }
}

/// Keyset pages of an inspection's annotations.
pub(crate) struct Pages<'a> {
    ctx: &'a Ctx,
    after: Option<String>,
    done: bool,
}

impl Pages<'_> {
    /// The next page, `None` after the last.
    pub(crate) async fn next(&mut self) -> Result<Option<Vec<AnnotationRow>>, WriteError> {
        if self.done {
            return Ok(None);
        }
        let rows = self.ctx.store.annotations_after(&self.ctx.inspection.name, self.after.as_deref(), PAGE).await?;
        self.done = (rows.len() as i64) < PAGE;
        match rows.last() {
            Some(last) => self.after = Some(last.name.annotation().to_string()),
            None => return Ok(None),
        }
        Ok(Some(rows))
    }
}

/// Media type and file extension of a format.
fn file_type(f: pb::ExportFormat) -> (&'static str, &'static str) {
    match f {
        pb::ExportFormat::Geojson => ("application/geo+json", "geojson"),
        pb::ExportFormat::CsvDefects => ("text/csv; charset=utf-8", "defects.csv"),
        pb::ExportFormat::CsvCondition => ("text/csv; charset=utf-8", "condition.csv"),
        pb::ExportFormat::Bcf => ("application/octet-stream", "bcf"),
        pb::ExportFormat::Html | pb::ExportFormat::Unspecified => ("text/html; charset=utf-8", "html"),
    }
}

async fn write(ctx: &Ctx, format: pb::ExportFormat, sink: &mut Sink) -> Result<(), WriteError> {
    match format {
        pb::ExportFormat::Geojson => geojson::write(ctx, sink).await?,
        pb::ExportFormat::CsvDefects => csv::defects(ctx, sink).await?,
        pb::ExportFormat::CsvCondition => csv::condition(ctx, sink).await?,
        pb::ExportFormat::Bcf => bcf::write(ctx, sink).await?,
        pb::ExportFormat::Html | pb::ExportFormat::Unspecified => html::write(ctx, sink).await?,
    }
    sink.flush().await?;
    Ok(())
}

impl Svc {
    /// Checks the inspection (NOT_FOUND before any byte is sent), then
    /// streams the file written by a task.
    #[instrument(name = "map_store.inspection.export", skip_all, fields(inspection = %r.get_ref().inspection))]
    pub(crate) async fn download_inspection_export(
        &self,
        r: Request<pb::DownloadInspectionExportRequest>,
    ) -> Result<ExportStream, Error> {
        let v = vc::export(&self.caller(&r)?, r.get_ref())?;
        let inspection = self.store.get_inspection(&v.inspection).await?;
        let (frame, georef) = match &inspection.map {
            Some(m) => {
                let map = self.store.get_map(m).await?;
                let georef = map.georeference.map(|g| Georef {
                    lat: g.latitude,
                    lon: g.longitude,
                    height: g.height,
                    map_to_enu: g.map_to_enu,
                });
                (Some(map.frame), georef)
            }
            None => (None, None),
        };
        let (media_type, ext) = file_type(v.format);
        let file_name = format!("{}-{}.{ext}", inspection.name.site(), inspection.name.inspection());
        let ctx = Ctx { store: self.store.clone(), inspection, frame, georef };
        let (tx, rx) = mpsc::channel(QUEUED_CHUNKS);
        let format = v.format;
        tokio::spawn(async move {
            let mut sink = Sink::new(tx.clone(), media_type, file_name);
            match write(&ctx, format, &mut sink).await {
                Ok(()) | Err(WriteError::Closed) => {}
                Err(WriteError::Failed(e)) => {
                    let _ = tx.send(Err(Status::from(e))).await;
                }
            }
        });
        Ok(Box::pin(tokio_stream::wrappers::ReceiverStream::new(rx)))
    }
}

/// `sim.v1.DefectType` as its short name ("crack", ...).
pub(crate) fn defect_name(t: i32) -> &'static str {
    match pb::DefectType::try_from(t) {
        Ok(pb::DefectType::Crack) => "crack",
        Ok(pb::DefectType::Spalling) => "spalling",
        Ok(pb::DefectType::Corrosion) => "corrosion",
        Ok(pb::DefectType::Efflorescence) => "efflorescence",
        Ok(pb::DefectType::Delamination) => "delamination",
        Ok(pb::DefectType::ExposedRebar) => "exposed-rebar",
        Ok(pb::DefectType::Scaling) => "scaling",
        Ok(pb::DefectType::Other) => "other",
        _ => "unspecified",
    }
}

/// The centre of an annotation's geometry's extent, if it has one.
pub(crate) fn centre(a: &AnnotationRow) -> Option<[f64; 3]> {
    let (lo, hi) = sim_store::compare::extent(a.geometry.as_ref()?);
    Some([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0])
}
