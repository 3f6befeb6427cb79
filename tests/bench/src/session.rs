//! `sim-bench session`: pose and annotation fan-out through real `Join`
//! streams. Starts the whole stack (`sim::Stack`) on a fresh PostgreSQL
//! database, creates a site/map/inspection per session, mints one token and
//! connects every participant through the gateway, one connection each.
//!
//! The load generator runs in the same process as the servers, so the figures
//! include the client's own CPU use, and latencies use one clock.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context as _;
use clap::Parser as _;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sim_kit::convert;
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_proto::v1::session_service_client::SessionServiceClient;
use tokio::sync::{mpsc, watch};
use tonic::transport::Channel;

/// Database, resources and token of the benchmark.
mod setup;

/// Arguments of `sim-bench session`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Participants per session (every third is a VR user in m_r, the others MR with alignments).
    #[arg(long, default_value_t = 10)]
    pub participants: usize,
    /// Concurrent sessions (one inspection each).
    #[arg(long, default_value_t = 1)]
    pub sessions: usize,
    /// Pose samples per second per participant.
    #[arg(long, default_value_t = 30.0)]
    pub hz: f64,
    /// Seconds of sending.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Seconds between two annotations of one participant.
    #[arg(long, default_value_t = 2.0)]
    pub annotation_every: f64,
    /// Every sender ticks at the same instant (the worst case) instead of at
    /// phases spread uniformly over one period, as independent devices do.
    #[arg(long)]
    pub phase_locked: bool,
    /// Seconds to keep receiving after the senders stop.
    #[arg(long, default_value_t = 2.0)]
    pub drain: f64,
    /// PostgreSQL admin URL used to create the benchmark database.
    #[arg(long, env = sim_kit::env::TEST_ADMIN_URL, default_value = "postgres://sim:sim@127.0.0.1:5432/postgres")]
    pub admin_url: String,
}

/// One participant of one session.
#[derive(Debug, Clone)]
struct Who {
    session: usize,
    index: usize,
    frame: &'static str,
    kind: pb::ParticipantKind,
    alignment: String,
}

/// When sending starts and stops (set once every participant has its snapshot).
#[derive(Debug, Clone, Copy)]
struct Window {
    start: Instant,
    stop: Instant,
    end: Instant,
}

/// Per-(session, participant) send counters.
#[derive(Debug)]
struct Sent {
    poses: Vec<AtomicU64>,
    annotations: Vec<AtomicU64>,
}

/// What one receiver saw.
#[derive(Debug, Default)]
struct Seen {
    poses: u64,
    batches: u64,
    poses_in_window: u64,
    pose_lat_us: Vec<u32>,
    ann_lat_us: Vec<u32>,
    /// Annotations from others: received count, and per sender the last k seen.
    ann_received: u64,
    ann_last: std::collections::HashMap<usize, u64>,
    ann_reordered: u64,
    last_seq: u64,
    seq_reordered: u64,
    resyncs: u64,
    errors: u64,
    first_error: Option<String>,
}

fn unix_nanos(t: SystemTime) -> u128 {
    t.duration_since(UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0)
}

fn micros_since(then_ns: u128, now: SystemTime) -> u32 {
    u32::try_from(unix_nanos(now).saturating_sub(then_ns) / 1000).unwrap_or(u32::MAX)
}

fn head(frame: &str, t: f64, i: usize) -> pb::RigidTransform {
    let phase = i as f64 * 0.37;
    let iso = Isometry3::from_parts(
        Translation3::new((t + phase).sin(), 1.6, (t + phase).cos()),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), t * 0.5 + phase),
    );
    convert::rigid_to_pb("head", frame, &iso)
}

fn req(m: In) -> pb::JoinRequest {
    pb::JoinRequest { message: Some(m) }
}

/// Sends poses at `hz` and an annotation every `every` seconds until `w.stop`.
async fn send_loop(
    tx: mpsc::Sender<pb::JoinRequest>,
    who: Who,
    n: usize,
    args: Args,
    w: Window,
    sent: Arc<Sent>,
    slot: usize,
) {
    let period = Duration::from_secs_f64(1.0 / args.hz.max(0.001));
    let phase = if args.phase_locked { Duration::ZERO } else { period.mul_f64(who.index as f64 / n as f64) };
    let mut tick = tokio::time::interval_at((w.start + phase).into(), period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let every = Duration::from_secs_f64(args.annotation_every.max(0.01));
    // Stagger the first annotation over one period so they do not arrive in bursts.
    let mut next_ann = w.start + every.mul_f64((who.index as f64 + 1.0) / n as f64);
    let mut k = 0u64;
    loop {
        tick.tick().await;
        let now = Instant::now();
        if now >= w.stop {
            return;
        }
        let t = (now - w.start).as_secs_f64();
        let st = SystemTime::now();
        let capture = prost_types::Timestamp::from(st);
        let pose = pb::PoseSample {
            head: Some(head(who.frame, t, who.index)),
            capture_time: Some(capture),
            ..Default::default()
        };
        if tx.send(req(In::Pose(pose))).await.is_err() {
            return;
        }
        sent.poses[slot].fetch_add(1, Ordering::Relaxed);
        if now >= next_ann {
            next_ann += every;
            let notes = format!("{} {} {}", who.index, k, unix_nanos(SystemTime::now()));
            let a = pb::Annotation {
                defect_type: pb::DefectType::Crack as i32,
                geometry: Some(pb::annotation::Geometry::Point(pb::Vector3 {
                    x: t.sin(),
                    y: 1.0,
                    z: who.index as f64,
                })),
                notes,
                ..Default::default()
            };
            let op = pb::AnnotationOperation {
                operation_id: format!("s{}-p{}-k{k}", who.session, who.index),
                operation: Some(pb::annotation_operation::Operation::Create(pb::AnnotationCreate {
                    annotation_id: String::new(),
                    annotation: Some(a),
                })),
            };
            if tx.send(req(In::Annotation(op))).await.is_err() {
                return;
            }
            sent.annotations[slot].fetch_add(1, Ordering::Relaxed);
            k += 1;
        }
    }
}

fn observe(seen: &mut Seen, me: usize, r: pb::JoinResponse, in_window: bool) {
    let now = SystemTime::now();
    if r.seq > 0 && !matches!(r.message, Some(Out::Snapshot(_))) {
        // Sequenced events must arrive in seq order.
        seen.seq_reordered += u64::from(r.seq <= seen.last_seq);
        seen.last_seq = r.seq;
    }
    match r.message {
        Some(Out::Poses(b)) => {
            seen.batches += 1;
            for p in b.poses {
                seen.poses += 1;
                seen.poses_in_window += u64::from(in_window);
                if let Some(ts) = p.pose.and_then(|s| s.capture_time) {
                    let ns =
                        u128::try_from(ts.seconds).unwrap_or(0) * 1_000_000_000 + u128::try_from(ts.nanos).unwrap_or(0);
                    seen.pose_lat_us.push(micros_since(ns, now));
                }
            }
        }
        Some(Out::Annotation(pb::AnnotationEvent { event: Some(pb::annotation_event::Event::Created(a)) })) => {
            let mut it = a.notes.split(' ').map(str::parse::<u128>);
            let (Some(Ok(from)), Some(Ok(k)), Some(Ok(sent_ns))) = (it.next(), it.next(), it.next()) else { return };
            let (from, k) = (usize::try_from(from).unwrap_or(usize::MAX - 1), u64::try_from(k).unwrap_or(0));
            if from == me {
                return;
            }
            seen.ann_received += 1;
            seen.ann_lat_us.push(micros_since(sent_ns, now));
            if seen.ann_last.get(&from).is_some_and(|last| k <= *last) {
                seen.ann_reordered += 1;
            }
            seen.ann_last.insert(from, k);
        }
        Some(Out::Snapshot(_)) => seen.resyncs += 1,
        Some(Out::Error(e)) => {
            seen.errors += 1;
            if seen.first_error.is_none() {
                seen.first_error = Some(format!("{}: {}", e.code, e.message));
            }
        }
        _ => {}
    }
}

/// Joins, waits for the window, sends and receives; returns what it saw.
async fn participant(
    ch: Channel,
    token: Arc<str>,
    who: Who,
    args: Args,
    joined: mpsc::Sender<()>,
    mut window: watch::Receiver<Option<Window>>,
    sent: Arc<Sent>,
) -> anyhow::Result<Seen> {
    let (tx, rx) = mpsc::channel(256);
    let hello = pb::Hello {
        inspection: setup::inspection(who.session),
        kind: who.kind as i32,
        device_id: format!("dev-{}-{}", who.session, who.index),
        display_name: format!("participant {}", who.index),
        local_frame: who.frame.into(),
        alignment: who.alignment.clone(),
        resume_after_seq: 0,
    };
    tx.send(req(In::Hello(hello))).await.context("hello")?;
    let request = setup::authed(&token, tokio_stream::wrappers::ReceiverStream::new(rx))?;
    let mut inbound = SessionServiceClient::new(ch).join(request).await.context("join")?.into_inner();
    match inbound.message().await.context("first message")?.and_then(|m| m.message) {
        Some(Out::Snapshot(s)) if s.aligned => {}
        other => anyhow::bail!("expected an aligned snapshot, got {other:?}"),
    }
    let _ = joined.send(()).await;
    let w = *window.wait_for(Option::is_some).await.context("window")?;
    let w = w.ok_or_else(|| anyhow::anyhow!("no window"))?;
    let slot = who.session * args.participants + who.index;
    let me = who.index;
    let sender = tokio::spawn(send_loop(tx.clone(), who, args.participants, args, w, sent, slot));
    let mut seen = Seen::default();
    let end = tokio::time::sleep_until(w.end.into());
    tokio::pin!(end);
    loop {
        let msg = tokio::select! {
            m = inbound.message() => m,
            () = &mut end => break,
        };
        match msg {
            Ok(Some(r)) => observe(&mut seen, me, r, Instant::now() <= w.stop),
            Ok(None) => break,
            Err(e) => {
                seen.errors += 1;
                if seen.first_error.is_none() {
                    seen.first_error = Some(e.to_string());
                }
                break;
            }
        }
    }
    let _ = sender.await;
    drop(tx);
    Ok(seen)
}

/// Process CPU seconds (user + system) from /proc/self/stat.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return f64::NAN };
    let Some((_, rest)) = stat.rsplit_once(')') else { return f64::NAN };
    let f: Vec<&str> = rest.split_whitespace().collect();
    // After the command: state is field 3, utime 14 and stime 15 (1-based).
    let ticks = |i: usize| f.get(i).and_then(|s| s.parse::<f64>().ok()).unwrap_or(f64::NAN);
    // USER_HZ is 100 on every Linux architecture SIM targets.
    (ticks(11) + ticks(12)) / 100.0
}

/// Seconds this process's threads spent runnable but waiting for a CPU
/// (second field of /proc/self/task/*/schedstat, in ns).
fn run_queue_wait_seconds() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else { return f64::NAN };
    let wait_ns: u64 = tasks
        .filter_map(Result::ok)
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().nth(1).and_then(|v| v.parse::<u64>().ok()))
        .sum();
    wait_ns as f64 / 1e9
}

fn percentile_ms(sorted: &[u32], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    f64::from(sorted[i.min(sorted.len() - 1)]) / 1000.0
}

pub async fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.participants >= 2 && args.sessions >= 1, "need at least 2 participants and 1 session");
    anyhow::ensure!(args.hz > 0.0 && args.seconds > 0.0, "--hz and --seconds must be positive");
    let (db_url, db_name) = setup::fresh_database(&args.admin_url).await?;
    let objects = std::env::temp_dir().join(format!("sim-bench-objects-{}", uuid::Uuid::new_v4().simple()));
    let boot = format!("bench-{}", uuid::Uuid::new_v4().simple());
    let objects_dir = objects.display().to_string();
    let argv = [
        "sim",
        "--listen",
        "127.0.0.1:0",
        "--database-url",
        &db_url,
        "--database-max-connections",
        "16",
        "--object-store",
        &objects_dir,
        "--bootstrap-token",
        &boot,
        "--log",
        "error",
        "--concurrency-limit",
        "8192",
        "--request-timeout-secs",
        "3600",
        // One replica: the in-process bus (SIM_NATS_URL is ignored here).
        "--nats-url=",
    ];
    let stack = sim::Stack::start(&sim::Config::parse_from(argv)).await.context("starting the stack")?;
    let url = format!("http://{}", stack.gateway_addr);
    let setup_ch = Channel::from_shared(url.clone())?.connect().await?;
    for s in 0..args.sessions {
        setup::session(&setup_ch, &boot, s).await.with_context(|| format!("setting up session {s}"))?;
    }
    let token: Arc<str> = setup::token(&setup_ch, &boot, args.sessions).await?.into();
    eprintln!("stack up at {url}; {} sessions x {} participants", args.sessions, args.participants);

    let total = args.sessions * args.participants;
    let sent = Arc::new(Sent {
        poses: (0..total).map(|_| AtomicU64::new(0)).collect(),
        annotations: (0..total).map(|_| AtomicU64::new(0)).collect(),
    });
    let (joined_tx, mut joined_rx) = mpsc::channel(total);
    let (win_tx, win_rx) = watch::channel(None);
    let mut tasks = Vec::with_capacity(total);
    for s in 0..args.sessions {
        for i in 0..args.participants {
            let (frame, kind, alignment) = match i % 3 {
                0 => ("m_r", pb::ParticipantKind::VrHeadset, String::new()),
                1 => ("m_q1", pb::ParticipantKind::MrHeadset, setup::alignment(s, 1)),
                _ => ("m_q2", pb::ParticipantKind::MrHeadset, setup::alignment(s, 2)),
            };
            let who = Who { session: s, index: i, frame, kind, alignment };
            let ch = Channel::from_shared(url.clone())?.connect().await?;
            let t = tokio::spawn(participant(
                ch,
                token.clone(),
                who,
                args.clone(),
                joined_tx.clone(),
                win_rx.clone(),
                sent.clone(),
            ));
            tasks.push(t);
        }
    }
    drop(joined_tx);
    for n in 0..total {
        tokio::time::timeout(Duration::from_secs(60), joined_rx.recv())
            .await
            .with_context(|| format!("only {n} of {total} participants joined"))?
            .ok_or_else(|| anyhow::anyhow!("a participant failed to join ({n} of {total} joined)"))?;
    }
    let start = Instant::now() + Duration::from_millis(200);
    let stop = start + Duration::from_secs_f64(args.seconds);
    let w = Window { start, stop, end: stop + Duration::from_secs_f64(args.drain) };
    win_tx.send(Some(w)).ok();
    let probe = tokio::spawn(stall_probe(stop));
    tokio::time::sleep_until(start.into()).await;
    let (cpu0, wait0) = (cpu_seconds(), run_queue_wait_seconds());
    tokio::time::sleep_until(stop.into()).await;
    let (cpu, wait) = (cpu_seconds() - cpu0, run_queue_wait_seconds() - wait0);
    eprintln!("sending done; draining {} s", args.drain);

    let mut all = Vec::with_capacity(total);
    for t in tasks {
        all.push(t.await.context("participant task")??);
    }
    let mut stalls = probe.await.context("stall probe")?;
    stalls.sort_unstable();
    let stats = stack.session_stats.clone();
    stack.stop().await;
    let _ = std::fs::remove_dir_all(&objects);
    setup::drop_database(&args.admin_url, &db_name).await;
    report(&args, &sent, all, cpu, wait, &stats, &stalls);
    Ok(())
}

/// How late a 1 ms timer fires on the shared runtime, in µs, until `stop`:
/// a runtime worker busy with one long poll (or starved of a CPU) shows here
/// as a late wake-up, whatever task it delays.
async fn stall_probe(stop: Instant) -> Vec<u32> {
    let mut late = Vec::new();
    while Instant::now() < stop {
        let due = Instant::now() + Duration::from_millis(1);
        tokio::time::sleep_until(due.into()).await;
        late.push(u32::try_from(due.elapsed().as_micros()).unwrap_or(u32::MAX));
    }
    late
}

fn report(args: &Args, sent: &Sent, all: Vec<Seen>, cpu: f64, wait: f64, stats: &sim_session::Stats, stalls: &[u32]) {
    let n = args.participants;
    let load = |v: &[AtomicU64], i: usize| v[i].load(Ordering::Relaxed);
    let (mut expected_poses, mut expected_ann, mut dropped) = (0u64, 0u64, 0u64);
    let (mut pose_lat, mut ann_lat) = (Vec::new(), Vec::new());
    let mut batches = 0u64;
    let (mut delivered, mut in_window, mut ann_recv, mut reordered, mut seq_reordered, mut resyncs, mut errors) =
        (0, 0, 0, 0, 0, 0, 0);
    let mut first_error = None;
    for (slot, seen) in all.into_iter().enumerate() {
        let base = slot / n * n;
        let others = (base..base + n).filter(|j| *j != slot);
        let exp_p: u64 = others.clone().map(|j| load(&sent.poses, j)).sum();
        let exp_a: u64 = others.map(|j| load(&sent.annotations, j)).sum();
        expected_poses += exp_p;
        expected_ann += exp_a;
        dropped += exp_a.saturating_sub(seen.ann_received);
        delivered += seen.poses;
        batches += seen.batches;
        in_window += seen.poses_in_window;
        ann_recv += seen.ann_received;
        reordered += seen.ann_reordered;
        seq_reordered += seen.seq_reordered;
        resyncs += seen.resyncs;
        errors += seen.errors;
        if first_error.is_none() {
            first_error = seen.first_error;
        }
        pose_lat.extend(seen.pose_lat_us);
        ann_lat.extend(seen.ann_lat_us);
    }
    pose_lat.sort_unstable();
    ann_lat.sort_unstable();
    let poses_sent: u64 = (0..sent.poses.len()).map(|i| load(&sent.poses, i)).sum();
    let ann_sent: u64 = (0..sent.annotations.len()).map(|i| load(&sent.annotations, i)).sum();
    let cores = std::thread::available_parallelism().map(|c| c.get()).unwrap_or(1);
    let out = serde_json::json!({
        "poses_per_s_delivered": in_window as f64 / args.seconds,
        "pose_latency_p50_ms": percentile_ms(&pose_lat, 50.0),
        "pose_latency_p99_ms": percentile_ms(&pose_lat, 99.0),
        "annotation_latency_p99_ms": percentile_ms(&ann_lat, 99.0),
        "coalesced": expected_poses.saturating_sub(delivered),
        "coalesced_source": "client side: poses sent by the other participants of each receiver's session minus poses it received (includes any pose still in flight at the end)",
        "coalesced_server": stats.coalesced_poses(),
        "pose_batches_received": batches,
        "poses_per_batch": if batches > 0 { delivered as f64 / batches as f64 } else { 0.0 },
        "server_resyncs": stats.resyncs(),
        "cpu_percent": cpu / args.seconds * 100.0,
        "cpu_percent_note": "whole process (servers + load generator), summed over cores",
        "cores": cores,
        "run_queue_wait_percent": wait / args.seconds * 100.0,
        "run_queue_wait_note": "time the process's threads were runnable but not on a CPU (schedstat), summed over threads, per wall second",
        "timer_late_p99_ms": percentile_ms(stalls, 99.0),
        "timer_late_max_ms": percentile_ms(stalls, 100.0),
        "timer_late_note": "lateness of a 1 ms timer on the shared runtime: long polls or CPU starvation",
        "loadavg": std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim(),
        "participants": n,
        "sessions": args.sessions,
        "hz": args.hz,
        "phase_locked": args.phase_locked,
        "seconds": args.seconds,
        "poses_sent": poses_sent,
        "poses_sent_per_s": poses_sent as f64 / args.seconds,
        "poses_expected": expected_poses,
        "poses_delivered": delivered,
        "pose_latency_p90_ms": percentile_ms(&pose_lat, 90.0),
        "pose_latency_max_ms": percentile_ms(&pose_lat, 100.0),
        "annotation_latency_p50_ms": percentile_ms(&ann_lat, 50.0),
        "annotations_sent": ann_sent,
        "annotations_expected": expected_ann,
        "annotations_received": ann_recv,
        "annotations_dropped": dropped,
        "annotations_reordered": reordered,
        "seq_reordered": seq_reordered,
        "resync_snapshots": resyncs,
        "session_errors": errors,
        "first_error": first_error,
    });
    println!("{out}");
}
