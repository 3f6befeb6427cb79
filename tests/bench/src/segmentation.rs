//! `sim-bench segmentation (--dataset DIR | --rendered-defects) [--backend NAME] [--also NAME..] [--mode region|thin]`:
//! the standard click protocol ([`sim_segment::eval`]: first click at the object's
//! interior point farthest from its boundary, each next click at the interior point
//! farthest from the boundary of the largest error region, up to 20 clicks) through
//! the real service path. The segmentation gRPC server runs in-process on
//! 127.0.0.1:0; every round is one signed `Segment` call with the image PNG, all
//! clicks so far (pixel centres, `x + 0.5`, the proto's pixel convention) and the
//! previous round's mask PNG, as clients send them. `--rendered-defects` runs the
//! rendered small-defect set ([`crate::segmentation_defects`]) instead of a dataset
//! directory; `--also` runs more backends on the same set in the same process
//! (e.g. the plain GrabCut baseline). The last line is one JSON object;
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
use sim_segment::eval::{EvalConfig, run_pairs, run_with};
use sim_segment::{Image, Mode, SegmentError, SegmentInput, SegmentOutput, Segmenter, codec};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

const SECRET: &[u8] = b"sim-bench-segmentation-secret";

/// Arguments of `sim-bench segmentation`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Dataset directory with `images/` and `masks/` (matched by file stem).
    #[arg(long, required_unless_present = "rendered_defects")]
    pub dataset: Option<PathBuf>,
    /// The rendered small-defect set (0.2-5 % of a 640x480 frame at 1-7.5 m) instead of a dataset.
    #[arg(long, conflicts_with = "dataset")]
    pub rendered_defects: bool,
    /// More backends to run on the same set after `--backend`, e.g. `grabcut` (the baseline).
    #[arg(long, num_args = 1..)]
    pub also: Vec<String>,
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
            let p = pb::Point2 { x: f64::from(s.x) + 0.5, y: f64::from(s.y) + 0.5 };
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
    let rendered = if args.rendered_defects {
        let t = std::time::Instant::now();
        let set = tokio::task::spawn_blocking(crate::segmentation_defects::rendered_set).await??;
        println!("rendered {} defect views in {:.1} s", set.len(), t.elapsed().as_secs_f64());
        Some(Arc::new(set))
    } else {
        None
    };
    let mut runs = Vec::new();
    for backend in std::iter::once(&args.backend).chain(&args.also) {
        let name = if backend.is_empty() { config.backend.clone() } else { backend.clone() };
        let seg = Arc::new(GrpcSegmenter {
            client: client.clone(),
            handle: tokio::runtime::Handle::current(),
            backend: backend.clone(),
            name,
            png: Mutex::new(None),
            cpu_ns: AtomicU64::new(0),
            calls: AtomicU64::new(0),
        });
        let counters = seg.clone();
        let cfg = EvalConfig { max_clicks: args.max_clicks, mode, limit: args.limit, ..EvalConfig::default() };
        let (dataset, set) = (args.dataset.clone(), rendered.clone());
        let report = tokio::task::spawn_blocking(move || match (set, dataset) {
            (Some(set), _) => {
                let pairs = set.iter().map(|(n, i, m)| Ok((n.clone(), i.clone(), m.clone())));
                run_pairs("rendered-defects", pairs, seg.as_ref(), &cfg)
            }
            (None, Some(d)) => run_with(&d, seg.as_ref(), &cfg),
            (None, None) => Err(SegmentError::BadImage("no dataset".into())),
        })
        .await??;
        let calls = counters.calls.load(Ordering::Relaxed).max(1);
        let cpu_ms = counters.cpu_ns.load(Ordering::Relaxed) as f64 / calls as f64 / 1e6;
        for r in &report.per_image {
            println!(
                "{:<22} noc90={:>2} iou@1={:.3} iou@5={:.3}",
                r.name,
                r.noc90,
                r.ious.first().copied().unwrap_or(0.0),
                r.ious.get(4).or(r.ious.last()).copied().unwrap_or(0.0)
            );
        }
        let curve = |v: &[f64]| v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(" ");
        println!("backend={} dataset={} mode={} miou@1={:.4}", report.backend, report.dataset, args.mode, report.miou1);
        println!("iou per click: {}", curve(&report.miou_curve));
        println!("boundary F ({} px) per click: {}", report.config.bf_tol, curve(&report.bf_curve));
        let line = serde_json::json!({
            "backend": report.backend,
            "dataset": report.dataset,
            "images": report.images,
            "noc85": report.noc85,
            "noc90": report.noc90,
            "miou_at_1": report.miou1,
            "miou_at_5": report.miou5,
            "area_ratio_at_5": report.area_ratio5,
            "boundary_f_at_5": report.bf5,
            "ms_per_click": report.ms_per_click,
            "cpu_ms_per_click": cpu_ms,
            "calls": calls,
        });
        println!("{line}");
        runs.push(line);
    }
    shutdown.cancel();
    let _ = serving.await;
    if runs.len() > 1 {
        println!("{}", serde_json::json!({ "runs": runs }));
    }
    Ok(())
}
