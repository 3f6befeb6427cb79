//! Operations on a session stream follow the one policy by the participant's
//! role (from its token), never by the `kind` it declares (issue 13, finding
//! 1); `NotifySiteChange` accepts only internal calls (finding 2).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use nalgebra::Isometry3;
use sim_kit::convert;
use sim_kit::policy::{self, ROLES, StreamOp};
use sim_kit::principal::Role;
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_proto::v1::session_service_client::SessionServiceClient;
use sim_tests::session::{Peer, hello, join};
use sim_tests::*;
use tonic::Code;

const SITE: &str = "s";
const INSPECTION: &str = "sites/s/inspections/visit";

fn role_pb(r: Role) -> pb::Role {
    match r {
        Role::Inspector => pb::Role::Inspector,
        Role::RemoteExpert => pb::Role::RemoteExpert,
        Role::Robot => pb::Role::Robot,
        Role::AssetManager => pb::Role::AssetManager,
        Role::Admin => pb::Role::Admin,
    }
}

/// Site, map (frame m_r), structure, inspection; alignments `a-{n}` from `m_{n}` into m_r.
async fn world(sb: &Sandbox, n: usize) {
    site(sb, SITE).await;
    let mut ms = sb.map_store();
    let structure = pb::Structure { display_name: "b".into(), structure_type: "bridge".into(), ..Default::default() };
    let req = pb::CreateStructureRequest {
        parent: format!("sites/{SITE}"),
        structure: Some(structure),
        structure_id: "bridge".into(),
        request_id: String::new(),
    };
    ms.create_structure(authed(BOOTSTRAP, req)).await.unwrap();
    let map = pb::Map {
        display_name: "m".into(),
        kind: pb::MapKind::PointCloud as i32,
        frame: "m_r".into(),
        ..Default::default()
    };
    let req = pb::CreateMapRequest {
        parent: format!("sites/{SITE}"),
        map: Some(map),
        map_id: "main".into(),
        request_id: String::new(),
    };
    ms.create_map(authed(BOOTSTRAP, req)).await.unwrap();
    let insp = pb::Inspection {
        structure: format!("sites/{SITE}/structures/bridge"),
        map: format!("sites/{SITE}/maps/main"),
        display_name: "visit".into(),
        ..Default::default()
    };
    let req = pb::CreateInspectionRequest {
        parent: format!("sites/{SITE}"),
        inspection: Some(insp),
        inspection_id: "visit".into(),
        request_id: String::new(),
    };
    ms.create_inspection(authed(BOOTSTRAP, req)).await.unwrap();
    for i in 0..n {
        let a = pb::Alignment {
            map: format!("sites/{SITE}/maps/main"),
            device_id: format!("d{i}"),
            transform: Some(convert::rigid_to_pb(&format!("m_{i}"), "m_r", &Isometry3::identity())),
            inlier_count: 120,
            ..Default::default()
        };
        let req = pb::CreateAlignmentRequest {
            parent: format!("sites/{SITE}"),
            alignment: Some(a),
            alignment_id: format!("a-{i}"),
            request_id: String::new(),
        };
        ms.create_alignment(authed(BOOTSTRAP, req)).await.unwrap();
    }
}

fn kind_for(role: Role) -> pb::ParticipantKind {
    match role {
        Role::Inspector => pb::ParticipantKind::MrHeadset,
        Role::RemoteExpert | Role::Admin => pb::ParticipantKind::VrHeadset,
        Role::Robot => pb::ParticipantKind::Robot,
        Role::AssetManager => pb::ParticipantKind::Observer,
    }
}

fn point_annotation(frame: &str) -> pb::Annotation {
    pb::Annotation {
        defect_type: pb::DefectType::Crack as i32,
        geometry: Some(pb::annotation::Geometry::Boundary(pb::Polygon3 {
            frame: frame.into(),
            exterior: Some(pb::Ring3 {
                points: vec![v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(1.0, 0.0, 1.0), v(0.0, 0.0, 1.0)],
            }),
            holes: vec![],
        })),
        ..Default::default()
    }
}

/// `op` as the participant in frame `frame` sends it.
fn message(op: StreamOp, frame: &str, i: usize, stored: &pb::Annotation) -> In {
    let id = format!("op-{i}");
    match op {
        StreamOp::Pose => In::Pose(pb::PoseSample {
            head: Some(convert::rigid_to_pb("head", frame, &Isometry3::identity())),
            ..Default::default()
        }),
        StreamOp::Alignment => In::Alignment(format!("sites/{SITE}/alignments/a-{i}")),
        StreamOp::AnnotationCreate => In::Annotation(pb::AnnotationOperation {
            operation_id: id,
            operation: Some(pb::annotation_operation::Operation::Create(pb::AnnotationCreate {
                annotation_id: String::new(),
                annotation: Some(point_annotation(frame)),
            })),
        }),
        StreamOp::AnnotationUpdate => In::Annotation(pb::AnnotationOperation {
            operation_id: id,
            operation: Some(pb::annotation_operation::Operation::Update(pb::AnnotationUpdate {
                annotation: Some(pb::Annotation {
                    name: stored.name.clone(),
                    version: stored.version,
                    notes: "x".into(),
                    ..Default::default()
                }),
                update_paths: vec!["notes".into()],
            })),
        }),
        StreamOp::AnnotationDelete => In::Annotation(pb::AnnotationOperation {
            operation_id: id,
            operation: Some(pb::annotation_operation::Operation::Delete(pb::AnnotationDelete {
                name: format!("{INSPECTION}/annotations/nope-{i}"),
                version: 1,
            })),
        }),
        StreamOp::RobotTarget => In::RobotTarget(pb::RobotTarget {
            target_id: id,
            robot: "robot-0".into(),
            pose: Some(convert::rigid_to_pb("goal", frame, &Isometry3::identity())),
            dof: pb::RobotDof::Full6 as i32,
        }),
        StreamOp::RobotStatus => In::RobotStatus(pb::RobotStatus {
            target_id: id,
            state: pb::RobotTargetState::Accepted as i32,
            message: String::new(),
        }),
    }
}

/// Sends `m`, then a second hello as a barrier (refused synchronously with
/// FAILED_PRECONDITION); returns whether a role refusal came before it.
async fn refused_by_role(p: &mut Peer, m: In) -> bool {
    p.send(m).await;
    p.send(In::Hello(hello(INSPECTION, pb::ParticipantKind::Observer, "x", "x", ""))).await;
    let mut refused = false;
    loop {
        let msg = tokio::time::timeout(Duration::from_secs(10), p.rx.message()).await.unwrap().unwrap().unwrap();
        if let Some(Out::Error(e)) = msg.message {
            if e.code == Code::PermissionDenied as i32 && e.message.starts_with("role ") {
                refused = true;
            } else if e.code == Code::FailedPrecondition as i32 && e.message.starts_with("already joined") {
                return refused;
            }
        }
    }
}

#[tokio::test]
async fn every_stream_operation_follows_the_policy_by_role() {
    let sb = Sandbox::start().await;
    world(&sb, ROLES.len() + 1).await;
    // An annotation to update; a robot to target.
    let robot_tok = sb.token(pb::Role::Robot, &[SITE]).await;
    let robot = join(
        &sb,
        &robot_tok,
        hello(INSPECTION, pb::ParticipantKind::Robot, "robot-0", "m_5", &format!("sites/{SITE}/alignments/a-5")),
    )
    .await
    .unwrap();
    let stored = sb
        .map_store()
        .create_annotation(authed(
            BOOTSTRAP,
            pb::CreateAnnotationRequest {
                parent: INSPECTION.into(),
                annotation: Some(point_annotation("m_r")),
                annotation_id: "seed".into(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap()
        .into_inner();
    let mut failures = Vec::new();
    for (i, role) in ROLES.into_iter().enumerate() {
        let tok = sb.token(role_pb(role), &[SITE]).await;
        let frame = format!("m_{i}");
        let h = hello(INSPECTION, kind_for(role), &format!("p-{i}"), &frame, &format!("sites/{SITE}/alignments/a-{i}"));
        let mut p = join(&sb, &tok, h).await.unwrap();
        for op in StreamOp::ALL {
            let refused = refused_by_role(&mut p, message(op, &frame, i, &stored)).await;
            if refused == policy::allows_op(role, op) {
                failures.push(format!("{} {}: refused={refused}", role.as_str(), op.as_str()));
            }
        }
    }
    assert!(failures.is_empty(), "stream operations differ from the policy: {failures:?}");
    // Nothing was stored for the read-only role.
    let listed = sb
        .map_store()
        .list_annotations(authed(
            BOOTSTRAP,
            pb::ListAnnotationsRequest { parent: INSPECTION.into(), ..Default::default() },
        ))
        .await
        .unwrap()
        .into_inner();
    let manager = format!("p-{}", ROLES.iter().position(|r| *r == Role::AssetManager).unwrap());
    assert!(listed.annotations.iter().all(|a| !a.author.contains(&manager)), "{listed:?}");
    drop(robot); // open streams would hold the shutdown for its grace period
    sb.stop().await;
}

/// Finding 1: an asset manager declaring itself a VR headset neither stores
/// annotations nor steers the robot; declaring itself a robot is refused.
#[tokio::test]
async fn a_read_only_role_cannot_write_through_a_session_whatever_its_kind() {
    let sb = Sandbox::start().await;
    world(&sb, 3).await;
    let robot_tok = sb.token(pb::Role::Robot, &[SITE]).await;
    let mut robot = join(
        &sb,
        &robot_tok,
        hello(INSPECTION, pb::ParticipantKind::Robot, "robot-0", "m_0", &format!("sites/{SITE}/alignments/a-0")),
    )
    .await
    .unwrap();
    let am = sb.token(pb::Role::AssetManager, &[SITE]).await;
    let mut vr = join(
        &sb,
        &am,
        hello(INSPECTION, pb::ParticipantKind::VrHeadset, "am-vr", "m_1", &format!("sites/{SITE}/alignments/a-1")),
    )
    .await
    .unwrap();
    let dummy = pb::Annotation::default();
    assert!(refused_by_role(&mut vr, message(StreamOp::AnnotationCreate, "m_1", 1, &dummy)).await);
    assert!(refused_by_role(&mut vr, message(StreamOp::RobotTarget, "m_1", 1, &dummy)).await);
    // The robot got no target.
    let got = tokio::time::timeout(Duration::from_millis(300), async {
        loop {
            match robot.rx.message().await {
                Ok(Some(pb::JoinResponse { message: Some(Out::RobotTarget(t)), .. })) => return Some(t),
                Ok(Some(_)) => continue,
                _ => return None,
            }
        }
    })
    .await;
    assert!(!matches!(got, Ok(Some(_))), "{got:?}");
    let listed = sb
        .map_store()
        .list_annotations(authed(
            BOOTSTRAP,
            pb::ListAnnotationsRequest { parent: INSPECTION.into(), ..Default::default() },
        ))
        .await
        .unwrap()
        .into_inner();
    assert!(listed.annotations.is_empty(), "{listed:?}");
    // An asset manager may not pose as a robot (robot targets go to robots).
    let (tx, out) = sim_tests::session::outbound(hello(INSPECTION, pb::ParticipantKind::Robot, "am-bot", "m_2", ""));
    let mut rx = SessionServiceClient::new(sb.channel.clone()).join(authed(&am, out)).await.unwrap().into_inner();
    let first = tokio::time::timeout(Duration::from_secs(10), rx.message()).await.unwrap().unwrap().unwrap();
    assert!(matches!(&first.message, Some(Out::Error(e)) if e.code == Code::PermissionDenied as i32), "{first:?}");
    drop((tx, rx, robot, vr));
    sb.stop().await;
}

/// Finding 2: no token may send `NotifySiteChange` (an asset manager moved a
/// live participant's alignment with it); a direct call to the session
/// service with a valid but non-internal principal is refused too.
#[tokio::test]
async fn notify_site_change_accepts_only_internal_calls() {
    let sb = Sandbox::start().await;
    world(&sb, 2).await;
    let req = || pb::NotifySiteChangeRequest {
        site: format!("sites/{SITE}"),
        panoramas: vec![],
        superseded_alignments: vec![pb::AlignmentSuperseded {
            old_alignment: format!("sites/{SITE}/alignments/a-0"),
            new_alignment: format!("sites/{SITE}/alignments/a-1"),
        }],
    };
    for role in ROLES {
        let tok = sb.token(role_pb(role), &[SITE]).await;
        let err =
            SessionServiceClient::new(sb.channel.clone()).notify_site_change(authed(&tok, req())).await.unwrap_err();
        assert_eq!(err.code(), Code::PermissionDenied, "{role:?}: {err:?}");
    }
    let err =
        SessionServiceClient::new(sb.channel.clone()).notify_site_change(authed(BOOTSTRAP, req())).await.unwrap_err();
    assert_eq!(err.code(), Code::PermissionDenied, "{err:?}");
    // Straight to the backend, signed but not marked internal.
    let ch = tonic::transport::Channel::from_shared(format!("http://{}", sb.stack.session_addr))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let p = sim_tests::internal::principal(Role::Admin, &["*"]);
    let mut direct =
        SessionServiceClient::with_interceptor(ch, sim_client::Sign::new(p.clone(), &sb.stack.internal_secret));
    let err = direct.notify_site_change(req()).await.unwrap_err();
    assert_eq!(err.code(), Code::PermissionDenied, "{err:?}");
    // As localization calls it: accepted.
    let mut internal = sim_tests::internal::sessions_as_localization(&sb, p).await;
    internal.notify_site_change(req()).await.unwrap();
    sb.stop().await;
}
