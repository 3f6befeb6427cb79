//! `sim-bench segmentation --dataset DIR [--backend NAME] [--mode region|thin]`:
//! the standard click protocol ([`sim_segment::eval`]: first click at the object's
//! interior point farthest from its boundary, each next click at the interior point
//! farthest from the boundary of the largest error region, up to 20 clicks) through
//! the real service path. The segmentation gRPC server runs in-process on
//! 127.0.0.1:0; every round is one signed `Segment` call with the image PNG, all
//! clicks so far and the previous round's mask PNG. The last line is one JSON object;
//! `ms_per_click` is wall time per round trip, `cpu_ms_per_click` the on-CPU time
//! of the whole process (client and server threads) per round trip, which a
//! loaded machine does not inflate.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use sim_client::Sign;
use sim_kit::CancellationToken;
use sim_kit::principal::{Principal, Role, Verifier};
use sim_proto::v1 as pb;
use sim_proto::v1::segmentation_service_client::SegmentationServiceClient;
use sim_segment::eval::{EvalConfig, run_with};
use sim_segment::{Image, Mode, SegmentError, SegmentInput, SegmentOutput, Segmenter, codec};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

const SECRET: &[u8] = b"sim-bench-segmentation-secret";

/// Arguments of `sim-bench segmentation`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Dataset directory with `images/` and `masks/` (matched by file stem).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Backend name sent in every request (empty = the server default).
    #[arg(long, default_value = "")]
    pub backend: String,
    /// Segmentation mode: region or thin.
    #[arg(long, default_value = "region")]
    pub mode: String,
    /// Clicks per image.
    #[arg(long, default_value_t = 20)]
    pub max_clicks: usize,
    /// Only the first N images (sorted by name).
    #[arg(long)]
    pub limit: Option<usize>,
}

type Client = SegmentationServiceClient<InterceptedService<Channel, Sign>>;

/// A [`Segmenter`] that is one `Segment` RPC per round, so the evaluator drives the service.
struct GrpcSegmenter {
    client: Client,
    handle: tokio::runtime::Handle,
    backend: String,
    name: String,
    /// The current image's PNG, keyed by content hash (encoded once per image).
    png: Mutex<Option<(u64, Vec<u8>)>>,
    /// On-CPU time of the whole process (client + in-process server) inside
    /// `segment` calls, ns, and the number of calls.
    cpu_ns: AtomicU64,
    calls: AtomicU64,
}

/// On-CPU nanoseconds of every thread of this process (`/proc/self/task/*/schedstat`).
/// On a shared machine wall time mostly measures the scheduler; this measures the work.
fn process_cpu_ns() -> u64 {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else { return 0 };
    dir.filter_map(|e| e.ok())
        .filter_map(|e| std::fs::read_to_string(e.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next().and_then(|v| v.parse::<u64>().ok()))
        .sum()
}

fn rpc_error(what: &str, e: impl std::fmt::Display) -> SegmentError {
    SegmentError::BadImage(format!("{what}: {e}"))
}

impl GrpcSegmenter {
    fn image_png(&self, img: &Image) -> Result<Vec<u8>, SegmentError> {
        let key = img.content_hash();
        let mut cache = self.png.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((k, png)) = cache.as_ref()
            && *k == key
        {
            return Ok(png.clone());
        }
        let png = codec::encode_image(img)?;
        *cache = Some((key, png.clone()));
        Ok(png)
    }
}

/// Adds the CPU time since `.1` to the segmenter's totals when dropped (after the
/// response mask is decoded, so the client's share is counted too).
struct Count<'a>(&'a GrpcSegmenter, u64);

impl Drop for Count<'_> {
    fn drop(&mut self) {
        self.0.cpu_ns.fetch_add(process_cpu_ns().saturating_sub(self.1), Ordering::Relaxed);
        self.0.calls.fetch_add(1, Ordering::Relaxed);
    }
}

impl Segmenter for GrpcSegmenter {
    fn name(&self) -> &str {
        &self.name
    }
    fn segment(&self, input: &SegmentInput<'_>) -> Result<SegmentOutput, SegmentError> {
        let png = |data| Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data });
        let seeds = input.seeds.iter().map(|s| {
            let label = if s.is_positive() { pb::SeedLabel::Positive } else { pb::SeedLabel::Negative };
            let p = pb::Point2 { x: f64::from(s.x), y: f64::from(s.y) };
            pb::Seed { label: label as i32, position: Some(pb::seed::Position::Pixel(p)) }
        });
        let mode = match input.mode {
            Mode::Region => pb::SegmentationMode::Region,
            Mode::ThinStructure => pb::SegmentationMode::ThinStructure,
        };
        let req = pb::SegmentRequest {
            image: png(self.image_png(input.image)?),
            seeds: seeds.collect(),
            previous_mask: input.prev_mask.map(codec::encode_mask).transpose()?.and_then(png),
            mode: mode as i32,
            backend: self.backend.clone(),
            ..Default::default()
        };
        let mut c = self.client.clone();
        let cpu0 = process_cpu_ns();
        let _count = Count(self, cpu0);
        let resp = self
            .handle
            .block_on(c.segment(req))
            .map_err(|s| rpc_error("Segment", format!("{:?}: {}", s.code(), s.message())))?
            .into_inner();
        let data = resp.mask.map(|m| m.data).unwrap_or_default();
        let mask = codec::decode_mask_png(&data).map_err(|e| rpc_error("response mask", e))?;
        Ok(SegmentOutput { mask, quality: resp.quality as f32 })
    }
}

pub async fn run(args: Args) -> anyhow::Result<()> {
    let mode = match args.mode.as_str() {
        "region" => Mode::Region,
        "thin" => Mode::ThinStructure,
        m => anyhow::bail!("--mode {m:?}: use region or thin"),
    };
    let config = sim_segmentation::Config::default();
    let shutdown = CancellationToken::new();
    let (listener, addr) = sim_kit::server::bind("127.0.0.1:0").await?;
    let server = sim_segmentation::build(&config, Verifier::new(SECRET.to_vec()));
    let serving = tokio::spawn(server.serve(listener, shutdown.clone()));
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{addr}"))?.connect_lazy();
    let p = Principal { subject: "tokens/sim-bench".into(), role: Role::Inspector, sites: vec![], issued_at: 0 };
    let client = SegmentationServiceClient::with_interceptor(channel, Sign::new(p, SECRET))
        .max_decoding_message_size(config.server.max_message_bytes)
        .max_encoding_message_size(config.server.max_message_bytes);
    let name = if args.backend.is_empty() { config.backend.clone() } else { args.backend.clone() };
    let seg = Arc::new(GrpcSegmenter {
        client,
        handle: tokio::runtime::Handle::current(),
        backend: args.backend.clone(),
        name,
        png: Mutex::new(None),
        cpu_ns: AtomicU64::new(0),
        calls: AtomicU64::new(0),
    });
    let counters = seg.clone();
    let cfg = EvalConfig { max_clicks: args.max_clicks, mode, limit: args.limit, ..EvalConfig::default() };
    let dataset = args.dataset.clone();
    let report = tokio::task::spawn_blocking(move || run_with(&dataset, seg.as_ref(), &cfg)).await??;
    let calls = counters.calls.load(Ordering::Relaxed).max(1);
    let cpu_ms = counters.cpu_ns.load(Ordering::Relaxed) as f64 / calls as f64 / 1e6;
    shutdown.cancel();
    let _ = serving.await;
    for r in &report.per_image {
        println!(
            "{:<16} noc90={:>2} iou@5={:.3}",
            r.name,
            r.noc90,
            r.ious.get(4).or(r.ious.last()).copied().unwrap_or(0.0)
        );
    }
    let curve = |v: &[f64]| v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(" ");
    println!("backend={} dataset={} mode={} miou@1={:.4}", report.backend, report.dataset, args.mode, report.miou1);
    println!("iou per click: {}", curve(&report.miou_curve));
    println!("boundary F ({} px) per click: {}", report.config.bf_tol, curve(&report.bf_curve));
    let line = serde_json::json!({
        "images": report.images,
        "noc85": report.noc85,
        "noc90": report.noc90,
        "miou_at_5": report.miou5,
        "area_ratio_at_5": report.area_ratio5,
        "boundary_f_at_5": report.bf5,
        "ms_per_click": report.ms_per_click,
        "cpu_ms_per_click": cpu_ms,
        "calls": calls,
    });
    println!("{line}");
    Ok(())
}
