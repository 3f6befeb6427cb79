//! Demo step: live collaboration (thesis §5.4, §4.5). Two MR users with
//! different alignments, one VR user in the map frame and a robot join the
//! inspection's session; they see each other's head poses, a panorama
//! localized during the session appears to everyone, the VR user annotates a
//! point seen in that panorama, the MR users receive it in their own frames,
//! and the robot receives a target pose an MR user placed.
//!
//! The alignments and the panorama's pose are set here with known transforms
//! (synthetic), so the printed errors are exact; in the field they come from
//! `Localize` / `LocalizePanorama`.

use std::time::Duration;

use anyhow::Context as _;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};
use sim_kit::convert;
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_proto::v1::map_store_service_client::MapStoreServiceClient;
use sim_proto::v1::session_service_client::SessionServiceClient;
use tokio::sync::mpsc;
use tonic::Streaming;
use tonic::transport::Channel;

use crate::authed;

/// One joined participant.
struct Peer {
    name: &'static str,
    tx: mpsc::Sender<pb::JoinRequest>,
    rx: Streaming<pb::JoinResponse>,
}

impl Peer {
    async fn send(&self, m: In) -> anyhow::Result<()> {
        self.tx
            .send(pb::JoinRequest { message: Some(m) })
            .await
            .map_err(|_| anyhow::anyhow!("{}: stream closed", self.name))
    }

    /// The first message `f` accepts within 10 s.
    async fn until<T>(&mut self, what: &str, mut f: impl FnMut(Out) -> Option<T>) -> anyhow::Result<T> {
        let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
        loop {
            let msg = tokio::time::timeout_at(deadline, self.rx.message())
                .await
                .with_context(|| format!("{}: timed out waiting for {what}", self.name))??
                .with_context(|| format!("{}: stream ended waiting for {what}", self.name))?;
            if let Some(Out::Error(e)) = &msg.message {
                anyhow::bail!("{}: session error waiting for {what}: {} {}", self.name, e.code, e.message);
            }
            if let Some(t) = msg.message.and_then(&mut f) {
                return Ok(t);
            }
        }
    }
}

fn iso(t: [f64; 3], axis: Vector3<f64>, angle: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle),
    )
}

fn iso_of(t: Option<&pb::RigidTransform>) -> anyhow::Result<Isometry3<f64>> {
    Ok(convert::rigid("pose", t)?.iso)
}

fn point_of(a: &pb::Annotation) -> anyhow::Result<Point3<f64>> {
    match a.geometry.as_ref() {
        Some(pb::annotation::Geometry::Point(p)) => Ok(Point3::new(p.x, p.y, p.z)),
        other => anyhow::bail!("expected a point annotation, got {other:?}"),
    }
}

async fn join(ch: &Channel, tok: &str, name: &'static str, h: pb::Hello) -> anyhow::Result<(Peer, pb::Snapshot)> {
    let (tx, rx) = mpsc::channel(64);
    tx.send(pb::JoinRequest { message: Some(In::Hello(h)) }).await?;
    let stream = tokio_stream::wrappers::ReceiverStream::new(rx);
    let mut inbound = SessionServiceClient::new(ch.clone()).join(authed(tok, stream)?).await?.into_inner();
    let first = tokio::time::timeout(Duration::from_secs(10), inbound.message()).await.context("no snapshot")??;
    match first.and_then(|m| m.message) {
        Some(Out::Snapshot(s)) => Ok((Peer { name, tx, rx: inbound }, s)),
        other => anyhow::bail!("{name}: expected a snapshot first, got {other:?}"),
    }
}

async fn alignment(
    ms: &mut MapStoreServiceClient<Channel>,
    tok: &str,
    site: &str,
    map: &str,
    id: &str,
    from: &str,
    t: &Isometry3<f64>,
) -> anyhow::Result<String> {
    let a = pb::Alignment {
        map: map.into(),
        device_id: id.into(),
        transform: Some(convert::rigid_to_pb(from, "m_r", t)),
        inlier_count: 150,
        ..Default::default()
    };
    let req = pb::CreateAlignmentRequest {
        parent: site.into(),
        alignment: Some(a),
        alignment_id: id.into(),
        request_id: String::new(),
    };
    Ok(ms.create_alignment(authed(tok, req)?).await?.into_inner().name)
}

pub async fn run(ch: Channel, tok: &str, site: &str, map: &str, inspection: &str) -> anyhow::Result<Value> {
    println!("  [session] synthetic alignments and panorama pose (exact truth)");
    let mut ms = MapStoreServiceClient::new(ch.clone());
    let t1 = iso([1.5, -2.0, 0.25], Vector3::new(0.2, 0.1, 1.0), 0.7);
    let t2 = iso([-3.0, 0.75, 1.2], Vector3::new(1.0, -0.4, 0.3), 2.1);
    let t_robot = iso([4.0, 1.0, 0.0], Vector3::z(), -1.1);
    let a1 = alignment(&mut ms, tok, site, map, "demo-mr-1", "m_q1", &t1).await?;
    let a2 = alignment(&mut ms, tok, site, map, "demo-mr-2", "m_q2", &t2).await?;
    let ar = alignment(&mut ms, tok, site, map, "demo-robot", "m_robot", &t_robot).await?;
    let hello = |kind: pb::ParticipantKind, dev: &str, frame: &str, al: &str| pb::Hello {
        inspection: inspection.into(),
        kind: kind as i32,
        device_id: dev.into(),
        display_name: dev.into(),
        local_frame: frame.into(),
        alignment: al.into(),
        resume_after_seq: 0,
    };
    use pb::ParticipantKind as K;
    let (mut mr1, _) = join(&ch, tok, "mr-1", hello(K::MrHeadset, "mr-1", "m_q1", &a1)).await?;
    let (mut mr2, _) = join(&ch, tok, "mr-2", hello(K::MrHeadset, "mr-2", "m_q2", &a2)).await?;
    let (mut vr, _) = join(&ch, tok, "vr-1", hello(K::VrHeadset, "vr-1", "m_r", "")).await?;
    let (mut robot, snap) = join(&ch, tok, "robot-1", hello(K::Robot, "robot-1", "m_robot", &ar)).await?;
    println!(
        "  [session] joined: mr-1 (m_q1), mr-2 (m_q2), vr-1 (m_r), robot-1 (m_robot); robot snapshot lists {} participants",
        snap.participants.len()
    );

    // Head poses: mr-1's head reaches mr-2 (in m_q2) and vr-1 (in m_r).
    let head = iso([0.3, 1.6, -0.2], Vector3::y(), 0.4);
    mr1.send(In::Pose(pb::PoseSample {
        head: Some(convert::rigid_to_pb("head", "m_q1", &head)),
        ..Default::default()
    }))
    .await?;
    let head_of = |m: Out| match m {
        Out::Poses(b) => {
            b.poses.into_iter().find(|p| p.participant_id == "mr-1").and_then(|p| p.pose).and_then(|s| s.head)
        }
        _ => None,
    };
    let at_mr2 = iso_of(Some(&mr2.until("mr-1's head", head_of).await?))?;
    let at_vr = iso_of(Some(&vr.until("mr-1's head", head_of).await?))?;
    let pose_err = ((t2 * at_mr2).translation.vector - (t1 * head).translation.vector)
        .norm()
        .max((at_vr.translation.vector - (t1 * head).translation.vector).norm());
    println!("  [session] mr-1's head seen by mr-2 and vr-1 at the same physical place: error {pose_err:.2e} m");

    // A panorama localized during the session appears to everyone.
    let pano_pose = iso([3.0, 0.5, 1.6], Vector3::z(), 0.9);
    let pano = pb::Panorama {
        pose: Some(convert::rigid_to_pb("pano", "m_r", &pano_pose)),
        camera: Some(pb::EquirectangularIntrinsics { width: 2048, height: 1024 }),
        inlier_count: 240,
        ..Default::default()
    };
    let req = pb::CreatePanoramaRequest {
        parent: map.into(),
        panorama: Some(pano),
        panorama_id: "demo-pano".into(),
        request_id: String::new(),
    };
    let pano = ms.create_panorama(authed(tok, req)?).await?.into_inner();
    let notify = pb::NotifySiteChangeRequest {
        site: site.into(),
        panoramas: vec![pano.name.clone()],
        superseded_alignments: vec![],
    };
    // Live sessions learn of a panorama from localization (LocalizePanorama
    // calls NotifySiteChange internally); a token may not send it (policy).
    let refused = SessionServiceClient::new(ch.clone()).notify_site_change(authed(tok, notify)?).await;
    let notify_internal_only = matches!(&refused, Err(s) if s.code() == tonic::Code::PermissionDenied);
    let at_vr = pano;
    println!(
        "  [session] panorama {} stored in m_r (vr-1's frame); NotifySiteChange from a token refused: {notify_internal_only}",
        at_vr.name
    );

    // The VR user annotates what it sees 4 m away along a viewing ray of the panorama.
    let ray = Vector3::new(0.8, 0.3, -0.1).normalize();
    let p_pano = Point3::from(ray * 4.0);
    let p_r = iso_of(at_vr.pose.as_ref())? * p_pano;
    let ann = pb::Annotation {
        defect_type: pb::DefectType::Crack as i32,
        geometry: Some(pb::annotation::Geometry::Point(pb::Vector3 { x: p_r.x, y: p_r.y, z: p_r.z })),
        notes: "crack seen in the panorama (demo)".into(),
        ..Default::default()
    };
    let op = pb::AnnotationOperation {
        operation_id: "demo-vr-1".into(),
        operation: Some(pb::annotation_operation::Operation::Create(pb::AnnotationCreate {
            annotation_id: String::new(),
            annotation: Some(ann),
        })),
    };
    vr.send(In::Annotation(op)).await?;
    let ack =
        vr.until("the annotation ack", |m| if let Out::AnnotationAck(a) = m { a.annotation } else { None }).await?;
    let created = |m: Out| match m {
        Out::Annotation(pb::AnnotationEvent { event: Some(pb::annotation_event::Event::Created(a)) }) => Some(a),
        _ => None,
    };
    let q1 = point_of(&mr1.until("the annotation", created).await?)?;
    let q2 = point_of(&mr2.until("the annotation", created).await?)?;
    let ann_err = (t1 * q1 - p_r).norm().max((t2 * q2 - p_r).norm());
    println!(
        "  [session] vr-1 stored {} (version {}); mr-1 got it in m_q1, mr-2 in m_q2: physical error {ann_err:.2e} m",
        ack.name, ack.version
    );

    // mr-1 places a target for the ground robot in its own frame.
    let target_q1 = iso([0.5, 2.0, 0.0], Vector3::z(), 0.3);
    let target = pb::RobotTarget {
        target_id: "demo-goal-1".into(),
        robot: "robot-1".into(),
        pose: Some(convert::rigid_to_pb("target", "m_q1", &target_q1)),
        dof: pb::RobotDof::Full6 as i32,
    };
    mr1.send(In::RobotTarget(target)).await?;
    let got = robot.until("the target", |m| if let Out::RobotTarget(t) = m { Some(t) } else { None }).await?;
    let at_robot = iso_of(got.pose.as_ref())?;
    let target_err = ((t_robot * at_robot).translation.vector - (t1 * target_q1).translation.vector).norm();
    robot
        .send(In::RobotStatus(pb::RobotStatus {
            target_id: got.target_id.clone(),
            state: pb::RobotTargetState::Reached as i32,
            message: "arrived".into(),
        }))
        .await?;
    let status = mr1.until("the robot status", |m| if let Out::RobotStatus(s) = m { Some(s) } else { None }).await?;
    println!(
        "  [session] robot-1 received the target in m_robot (error {target_err:.2e} m) and reported state {}",
        status.state
    );

    let ok = pose_err < 1e-9
        && ann_err < 1e-9
        && target_err < 1e-9
        && notify_internal_only
        && status.state == pb::RobotTargetState::Reached as i32;
    Ok(json!({
        "step": "session",
        "ok": ok,
        "synthetic": "alignments and panorama pose are set with known transforms",
        "pose_error_m": pose_err,
        "annotation_error_m": ann_err,
        "robot_target_error_m": target_err,
        "panorama": at_vr.name,
        "annotation": ack.name,
        "notify_site_change_internal_only": notify_internal_only,
    }))
}
