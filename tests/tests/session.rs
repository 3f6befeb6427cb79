//! The session service end to end: through the gateway with real tokens and
//! the real map store (PostgreSQL), participants in different local frames.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use clap::Parser as _;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use sim_kit::convert;
use sim_kit::principal::{Principal, Role, Verifier};
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_proto::v1::session_service_client::SessionServiceClient;
use sim_tests::session::{self, iso_of, join, outbound, peer};
use sim_tests::*;
use tonic::Code;
use tonic::transport::Channel;

const SITE: &str = "bridge-s";
const INSPECTION: &str = "sites/bridge-s/inspections/visit-1";
const TOL: f64 = 1e-9;

fn hello(kind: pb::ParticipantKind, device: &str, frame: &str, alignment: &str) -> pb::Hello {
    session::hello(INSPECTION, kind, device, frame, alignment)
}

fn close(a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
    let (qa, qb) = (a.rotation.coords, b.rotation.coords);
    (a.translation.vector - b.translation.vector).norm() < TOL && (qa - qb).norm().min((qa + qb).norm()) < TOL
}

fn point_of(a: &pb::Annotation) -> Point3<f64> {
    match a.geometry.as_ref() {
        Some(pb::annotation::Geometry::Point(p)) => Point3::new(p.x, p.y, p.z),
        other => panic!("expected a point geometry, got {other:?}"),
    }
}

fn iso(t: [f64; 3], axis: [f64; 3], angle: f64) -> Isometry3<f64> {
    let axis = nalgebra::Unit::new_normalize(Vector3::new(axis[0], axis[1], axis[2]));
    Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), UnitQuaternion::from_axis_angle(&axis, angle))
}

/// The alignments of the test: T_{m_q1}^{m_r}, T_{m_q2}^{m_r}, T_{m_robot}^{m_r}.
struct World {
    t1: Isometry3<f64>,
    t2: Isometry3<f64>,
    tr: Isometry3<f64>,
    mr: String,
    vr: String,
    robot: String,
}

async fn alignment(sb: &Sandbox, tok: &str, id: &str, from: &str, t: &Isometry3<f64>) -> String {
    let a = sb
        .map_store()
        .create_alignment(authed(
            tok,
            pb::CreateAlignmentRequest {
                parent: format!("sites/{SITE}"),
                alignment: Some(pb::Alignment {
                    map: format!("sites/{SITE}/maps/main"),
                    device_id: id.into(),
                    transform: Some(convert::rigid_to_pb(from, "m_r", t)),
                    inlier_count: 120,
                    ..Default::default()
                }),
                alignment_id: id.into(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(a.name, format!("sites/{SITE}/alignments/{id}"));
    a.name
}

/// Site, structure, map (frame m_r), inspection, three alignments, tokens.
async fn world(sb: &Sandbox) -> World {
    site(sb, SITE).await;
    let mut ms = sb.map_store();
    ms.create_structure(authed(
        BOOTSTRAP,
        pb::CreateStructureRequest {
            parent: format!("sites/{SITE}"),
            structure: Some(pb::Structure {
                display_name: "bridge".into(),
                structure_type: "bridge".into(),
                ..Default::default()
            }),
            structure_id: "bridge".into(),
            request_id: String::new(),
        },
    ))
    .await
    .unwrap();
    ms.create_map(authed(
        BOOTSTRAP,
        pb::CreateMapRequest {
            parent: format!("sites/{SITE}"),
            map: Some(pb::Map {
                display_name: "slam".into(),
                kind: pb::MapKind::PointCloud as i32,
                frame: "m_r".into(),
                ..Default::default()
            }),
            map_id: "main".into(),
            request_id: String::new(),
        },
    ))
    .await
    .unwrap();
    let mr = sb.token(pb::Role::Inspector, &[SITE]).await;
    let vr = sb.token(pb::Role::RemoteExpert, &[SITE]).await;
    let robot = sb.token(pb::Role::Robot, &[SITE]).await;
    let insp = ms
        .create_inspection(authed(
            &mr,
            pb::CreateInspectionRequest {
                parent: format!("sites/{SITE}"),
                inspection: Some(pb::Inspection {
                    structure: format!("sites/{SITE}/structures/bridge"),
                    map: format!("sites/{SITE}/maps/main"),
                    display_name: "visit".into(),
                    ..Default::default()
                }),
                inspection_id: "visit-1".into(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(insp.name, INSPECTION);
    let t1 = iso([1.5, -2.0, 0.25], [0.2, 0.1, 1.0], 0.7);
    let t2 = iso([-3.0, 0.75, 1.2], [1.0, -0.4, 0.3], 2.1);
    let tr = iso([4.0, 1.0, 0.0], [0.0, 0.0, 1.0], -1.1);
    // The map store validates frames: an alignment into another frame is refused.
    let bad = ms
        .create_alignment(authed(
            &mr,
            pb::CreateAlignmentRequest {
                parent: format!("sites/{SITE}"),
                alignment: Some(pb::Alignment {
                    map: format!("sites/{SITE}/maps/main"),
                    device_id: "x".into(),
                    transform: Some(convert::rigid_to_pb("m_q1", "m_other", &t1)),
                    ..Default::default()
                }),
                alignment_id: String::new(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap_err();
    assert_eq!(bad.code(), Code::InvalidArgument, "{bad:?}");
    alignment(sb, &mr, "mr-1", "m_q1", &t1).await;
    alignment(sb, &mr, "mr-2", "m_q2", &t2).await;
    alignment(sb, &robot, "robot-1", "m_robot", &tr).await;
    World { t1, t2, tr, mr, vr, robot }
}

fn created(m: Out) -> Option<pb::Annotation> {
    match m {
        Out::Annotation(pb::AnnotationEvent { event: Some(pb::annotation_event::Event::Created(a)) }) => Some(a),
        _ => None,
    }
}

#[tokio::test]
async fn shared_frame_annotations_poses_snapshot_restart_access_and_robot() {
    let sb = Sandbox::start().await;
    let w = world(&sb).await;
    use pb::ParticipantKind as K;
    let al = |id: &str| format!("sites/{SITE}/alignments/{id}");

    // (a) two MR users with different alignments and one VR user in m_r.
    let mut mr1 = join(&sb, &w.mr, hello(K::MrHeadset, "mr-1", "m_q1", &al("mr-1"))).await.unwrap();
    let mut mr2 = join(&sb, &w.mr, hello(K::MrHeadset, "mr-2", "m_q2", &al("mr-2"))).await.unwrap();
    let mut vr = join(&sb, &w.vr, hello(K::VrHeadset, "vr-1", "m_r", "")).await.unwrap();
    for p in [&mr1, &mr2, &vr] {
        assert!(p.snapshot.aligned, "{:?}", p.snapshot);
    }
    mr2.until("vr joined (mr-2)", |m| {
        matches!(m, Out::ParticipantJoined(p) if p.participant_id == "vr-1").then_some(())
    })
    .await;
    mr1.until("vr joined (mr-1)", |m| {
        matches!(m, Out::ParticipantJoined(p) if p.participant_id == "vr-1").then_some(())
    })
    .await;

    let p_r = Point3::new(2.0, 1.0, 0.5);
    let ann = pb::Annotation {
        defect_type: pb::DefectType::Crack as i32,
        geometry: Some(pb::annotation::Geometry::Point(v(p_r.x, p_r.y, p_r.z))),
        notes: "crack at pier 2".into(),
        ..Default::default()
    };
    vr.send(In::Annotation(pb::AnnotationOperation {
        operation_id: "op-1".into(),
        operation: Some(pb::annotation_operation::Operation::Create(pb::AnnotationCreate {
            annotation_id: "crack-1".into(),
            annotation: Some(ann),
        })),
    }))
    .await;
    let ack = vr.until("ack", |m| if let Out::AnnotationAck(a) = m { Some(a) } else { None }).await;
    assert_eq!(ack.operation_id, "op-1");
    let name = format!("{INSPECTION}/annotations/crack-1");
    assert_eq!(ack.annotation.as_ref().unwrap().name, name);
    let a1 = mr1.until("annotation at mr-1", created).await;
    let a2 = mr2.until("annotation at mr-2", created).await;
    assert_eq!((a1.name.as_str(), a2.name.as_str()), (name.as_str(), name.as_str()));
    let (q1, q2) = (point_of(&a1), point_of(&a2));
    assert!(
        (q1 - p_r).norm() > 0.1 && (q2 - p_r).norm() > 0.1,
        "the MR users must receive it in their own frames, not in m_r"
    );
    assert!((w.t1 * q1 - p_r).norm() < TOL, "mr-1: {q1} does not map to {p_r}");
    assert!((w.t2 * q2 - p_r).norm() < TOL, "mr-2: {q2} does not map to {p_r}");
    assert!((w.t1 * q1 - w.t2 * q2).norm() < TOL, "the MR users see different physical points");

    // Poses: mr-1's head in m_q1 reaches mr-2 in m_q2 and vr in m_r.
    let head1 = iso([0.3, 1.6, -0.2], [0.0, 1.0, 0.2], 0.4);
    let sample = pb::PoseSample {
        head: Some(convert::rigid_to_pb("head", "m_q1", &head1)),
        capture_time: Some(prost_types::Timestamp { seconds: 1_700_000_000, nanos: 0 }),
        ..Default::default()
    };
    mr1.send(In::Pose(sample)).await;
    let from = |id: &'static str| {
        move |m: Out| match m {
            Out::Poses(b) => {
                b.poses.into_iter().find(|p| p.participant_id == id).and_then(|p| p.pose).and_then(|s| s.head)
            }
            _ => None,
        }
    };
    let at2 = mr2.until("mr-1 pose at mr-2", from("mr-1")).await;
    assert_eq!(at2.to_frame, "m_q2");
    assert!(close(&(w.t2 * iso_of(&at2)), &(w.t1 * head1)), "mr-2 sees mr-1 at the wrong place: {at2:?}");
    let at_vr = vr.until("mr-1 pose at vr", from("mr-1")).await;
    assert_eq!(at_vr.to_frame, "m_r");
    assert!(close(&iso_of(&at_vr), &(w.t1 * head1)));
    let head2 = iso([-0.5, 1.7, 0.1], [1.0, 0.0, 0.0], -0.3);
    mr2.send(In::Pose(pb::PoseSample {
        head: Some(convert::rigid_to_pb("head", "m_q2", &head2)),
        ..Default::default()
    }))
    .await;
    let at1 = mr1.until("mr-2 pose at mr-1", from("mr-2")).await;
    assert_eq!(at1.to_frame, "m_q1");
    assert!(close(&(w.t1 * iso_of(&at1)), &(w.t2 * head2)), "mr-1 sees mr-2 at the wrong place: {at1:?}");

    // (b) a late joiner's snapshot has the annotation and the participants.
    let late = join(&sb, &w.mr, hello(K::MrHeadset, "mr-late", "m_q2", &al("mr-2"))).await.unwrap();
    let snap = &late.snapshot;
    let mut ids: Vec<_> = snap.participants.iter().map(|p| p.participant_id.as_str()).collect();
    ids.sort_unstable();
    assert_eq!(ids, ["mr-1", "mr-2", "mr-late", "vr-1"]);
    assert_eq!(snap.annotations.len(), 1, "{snap:?}");
    assert_eq!(snap.annotations[0].name, name);
    assert!((w.t2 * point_of(&snap.annotations[0]) - p_r).norm() < TOL);
    let snap_pose = snap.poses.iter().find(|p| p.participant_id == "mr-1").and_then(|p| p.pose.clone()).unwrap();
    assert!(close(&(w.t2 * iso_of(snap_pose.head.as_ref().unwrap())), &(w.t1 * head1)));

    // (e) robot round trip: target from mr-1 in m_q1, received in m_robot.
    let mut robot = join(&sb, &w.robot, hello(K::Robot, "robot-1", "m_robot", &al("robot-1"))).await.unwrap();
    mr1.until("robot joined", |m| {
        matches!(m, Out::ParticipantJoined(p) if p.participant_id == "robot-1").then_some(())
    })
    .await;
    let y1 = iso([2.0, 0.5, 0.0], [0.1, 0.9, 0.3], 1.2);
    mr1.send(In::RobotTarget(pb::RobotTarget {
        target_id: "t-1".into(),
        robot: "robot-1".into(),
        pose: Some(convert::rigid_to_pb("target", "m_q1", &y1)),
        dof: pb::RobotDof::Full6 as i32,
    }))
    .await;
    let target = robot.until("robot target", |m| if let Out::RobotTarget(t) = m { Some(t) } else { None }).await;
    assert_eq!(target.target_id, "t-1");
    let y_robot = target.pose.as_ref().unwrap();
    assert_eq!(y_robot.to_frame, "m_robot");
    assert!(close(&(w.tr * iso_of(y_robot)), &(w.t1 * y1)), "target in the wrong place: {y_robot:?}");
    robot
        .send(In::RobotStatus(pb::RobotStatus {
            target_id: "t-1".into(),
            state: pb::RobotTargetState::Reached as i32,
            message: "ok".into(),
        }))
        .await;
    let status = mr1.until("robot status", |m| if let Out::RobotStatus(s) = m { Some(s) } else { None }).await;
    assert_eq!((status.target_id.as_str(), status.state), ("t-1", pb::RobotTargetState::Reached as i32));

    // (d) a token without the site is refused through the gateway.
    site(&sb, "elsewhere").await;
    let other = sb.token(pb::Role::Inspector, &["elsewhere"]).await;
    let refused = join(&sb, &other, hello(K::MrHeadset, "intruder", "m_q1", "")).await.expect_err("must be refused");
    assert_eq!(refused.code(), Code::PermissionDenied, "{refused:?}");

    // (c) a second, fresh session server sees the annotation stored through
    // the first (the session keeps no state of its own beyond the map store).
    drop((mr1, mr2, vr, late, robot));
    let mut cfg = sim_session::Config::parse_from(["sim-session"]);
    cfg.map_store_url = format!("http://{}", sb.stack.map_store_addr);
    let secret = sb.stack.internal_secret.clone();
    let server = sim_session::build(&cfg, Verifier::new(secret.clone())).await.unwrap();
    let (listener, addr) = sim_kit::server::bind("127.0.0.1:0").await.unwrap();
    let stop = sim_kit::CancellationToken::new();
    let serving = tokio::spawn(server.serve(listener, stop.clone()));
    let channel = Channel::from_shared(format!("http://{addr}")).unwrap().connect().await.unwrap();
    let principal = Principal {
        subject: "tokens/restart-check".into(),
        role: Role::Inspector,
        sites: vec![SITE.into()],
        issued_at: 0,
    };
    let mut client = SessionServiceClient::with_interceptor(channel, sim_client::Sign::new(principal, &secret));
    let (tx, out) = outbound(hello(K::MrHeadset, "mr-1", "m_q1", &al("mr-1")));
    let fresh = peer(tx, client.join(out).await).await.unwrap();
    assert_eq!(fresh.snapshot.annotations.len(), 1, "{:?}", fresh.snapshot);
    assert_eq!(fresh.snapshot.annotations[0].name, name);
    assert!((w.t1 * point_of(&fresh.snapshot.annotations[0]) - p_r).norm() < TOL);
    drop(fresh);
    stop.cancel();
    serving.await.unwrap().unwrap();
    sb.stop().await;
}

/// A panorama localized during the session reaches VR and MR users in their
/// frames; a superseded alignment (loop-closure recompute) moves the MR user
/// that used it, so everyone sees its content where it now belongs.
#[tokio::test]
async fn panoramas_and_superseded_alignments_reach_live_sessions() {
    let sb = Sandbox::start().await;
    let w = world(&sb).await;
    use pb::ParticipantKind as K;
    let al = |id: &str| format!("sites/{SITE}/alignments/{id}");
    let mut mr1 = join(&sb, &w.mr, hello(K::MrHeadset, "mr-1", "m_q1", &al("mr-1"))).await.unwrap();
    let mut vr = join(&sb, &w.vr, hello(K::VrHeadset, "vr-1", "m_r", "")).await.unwrap();
    assert!(vr.snapshot.panoramas.is_empty());
    mr1.until("vr joined", |m| matches!(m, Out::ParticipantJoined(p) if p.participant_id == "vr-1").then_some(()))
        .await;

    // A panorama placed in m_r (as LocalizePanorama stores it).
    let pano_pose = iso([3.0, 0.5, 1.6], [0.0, 0.0, 1.0], 0.9);
    let pano = sb
        .map_store()
        .create_panorama(authed(
            &w.mr,
            pb::CreatePanoramaRequest {
                parent: format!("sites/{SITE}/maps/main"),
                panorama: Some(pb::Panorama {
                    pose: Some(convert::rigid_to_pb("pano", "m_r", &pano_pose)),
                    camera: Some(pb::EquirectangularIntrinsics { width: 2048, height: 1024 }),
                    inlier_count: 300,
                    ..Default::default()
                }),
                panorama_id: "pano-1".into(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap()
        .into_inner();
    // Site changes come from localization (an internal call); through the
    // gateway no token may send one.
    let mut sessions =
        sim_tests::internal::sessions_as_localization(&sb, sim_tests::internal::principal(Role::Inspector, &[SITE]))
            .await;
    let notify = |panoramas: Vec<String>, superseded: Vec<pb::AlignmentSuperseded>| pb::NotifySiteChangeRequest {
        site: format!("sites/{SITE}"),
        panoramas,
        superseded_alignments: superseded,
    };
    let resp = sessions.notify_site_change(notify(vec![pano.name.clone()], vec![])).await.unwrap().into_inner();
    assert_eq!(resp.sessions_notified, 1);
    let added = |m: Out| if let Out::PanoramaAdded(p) = m { Some(p) } else { None };
    let at_vr = vr.until("panorama at vr", added).await;
    assert_eq!(at_vr.name, pano.name);
    assert!(close(&iso_of(at_vr.pose.as_ref().unwrap()), &pano_pose));
    let at_mr = mr1.until("panorama at mr-1", added).await;
    let p_mr = iso_of(at_mr.pose.as_ref().unwrap());
    assert_eq!(at_mr.pose.as_ref().unwrap().to_frame, "m_q1");
    assert!(close(&(w.t1 * p_mr), &pano_pose), "mr-1 must get the panorama in m_q1");
    // A late joiner's snapshot lists it.
    let late = join(&sb, &w.vr, hello(K::VrHeadset, "vr-late", "m_r", "")).await.unwrap();
    assert_eq!(late.snapshot.panoramas.iter().map(|p| p.name.as_str()).collect::<Vec<_>>(), [pano.name.as_str()]);

    // Loop closure: mr-1's alignment is recomputed as a new alignment.
    let t1_new = iso([1.6, -1.9, 0.25], [0.2, 0.1, 1.0], 0.72);
    let new_name = alignment(&sb, &w.mr, "mr-1-lc1", "m_q1", &t1_new).await;
    let sup = pb::AlignmentSuperseded { old_alignment: al("mr-1"), new_alignment: new_name.clone() };
    let resp = sessions.notify_site_change(notify(vec![], vec![sup])).await.unwrap().into_inner();
    assert_eq!(resp.sessions_notified, 1);
    mr1.until("alignment superseded", |m| {
        matches!(m, Out::AlignmentSuperseded(s) if s.new_alignment == new_name).then_some(())
    })
    .await;
    let snap = mr1.until("snapshot in the new frame", |m| if let Out::Snapshot(s) = m { Some(s) } else { None }).await;
    assert!(snap.aligned);
    let p_new = iso_of(snap.panoramas.iter().find(|p| p.name == pano.name).unwrap().pose.as_ref().unwrap());
    assert!(
        close(&(t1_new * p_new), &pano_pose),
        "after the recompute mr-1 sees the panorama through the new alignment"
    );
    vr.until("mr-1 realigned", |m| matches!(m, Out::AlignmentChanged(a) if a.participant_id == "mr-1").then_some(()))
        .await;
    // mr-1's head now maps into m_r with the new alignment. Poses are a
    // latest-wins stream (a headset sends one every frame), so mr-1 keeps
    // sending until vr-1 has one.
    let head = iso([0.1, 1.6, 0.0], [0.0, 1.0, 0.0], 0.2);
    let sample = pb::PoseSample { head: Some(convert::rigid_to_pb("head", "m_q1", &head)), ..Default::default() };
    let sender = {
        let tx = mr1.tx.clone();
        tokio::spawn(async move {
            for _ in 0..100 {
                if tx.send(pb::JoinRequest { message: Some(In::Pose(sample.clone())) }).await.is_err() {
                    return;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
    };
    let seen = vr
        .until("mr-1 pose at vr", |m| match m {
            Out::Poses(b) => {
                b.poses.into_iter().find(|p| p.participant_id == "mr-1").and_then(|p| p.pose).and_then(|s| s.head)
            }
            _ => None,
        })
        .await;
    sender.abort();
    assert!(close(&iso_of(&seen), &(t1_new * head)), "vr must see mr-1 through the recomputed alignment");

    // Bad input: unknown panorama, another site's names.
    let err = sessions
        .notify_site_change(notify(vec![format!("sites/{SITE}/maps/main/panoramas/nope")], vec![]))
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::NotFound, "{err:?}");
    let err = sessions
        .notify_site_change(notify(vec!["sites/other/maps/main/panoramas/p".into()], vec![]))
        .await
        .unwrap_err();
    assert_eq!(err.code(), Code::InvalidArgument, "{err:?}");
    assert!(err.message().contains("not of site"), "{err:?}");
}
