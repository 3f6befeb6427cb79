//! The frame round trip of thesis §5.4 through real streams: a pose and an
//! annotation sent by participant i in m_i reach participant j in m_j, a VR
//! user in m_r, and the map store, at values computed here by hand. The two
//! alignments rotate about different axes (the rotations do not commute) and
//! translate off those axes, so a transform applied in the wrong direction or
//! order anywhere on the way gives another value (or, for poses, a frame
//! mismatch and no pose at all).

mod support;

use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_session::bus::InProcessBus;
use support::*;

use pb::ParticipantKind::{MrHeadset, VrHeadset};

fn near(p: Point3<f64>, expected: [f64; 3]) -> bool {
    (p - Point3::from(expected)).norm() < 1e-9
}

#[tokio::test]
async fn a_pose_and_an_annotation_from_m_i_arrive_in_m_j_where_the_hand_computation_puts_them() {
    let h = Harness::start().await;
    // T_{m_i}^{m_r}: Rz(90°), then (1, 0, 0). T_{m_j}^{m_r}: Rx(90°), then (0, 2, 0).
    let t_i = Isometry3::from_parts(
        Translation3::new(1.0, 0.0, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2),
    );
    let t_j = Isometry3::from_parts(
        Translation3::new(0.0, 2.0, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2),
    );
    h.create_alignment("ai", "m_i", &t_i).await;
    h.create_alignment("aj", "m_j", &t_j).await;
    let (url, _) = h.session(h.config(), Arc::new(InProcessBus::new())).await;
    let (mut i, _, _) = Client::join(&url, hello("i1", MrHeadset, "dev-i", "m_i", "ai")).await;
    let (mut j, _, _) = Client::join(&url, hello("i1", MrHeadset, "dev-j", "m_j", "aj")).await;
    let (mut vr, _, _) = Client::join(&url, hello("i1", VrHeadset, "dev-vr", "m_r", "")).await;

    // X^{m_i} = (1, 2, 3).
    //   X^{m_r} = Rz(90°) X^{m_i} + (1, 0, 0) = (-2, 1, 3) + (1, 0, 0) = (-1, 1, 3);
    //   X^{m_j} = Rx(90°)^T (X^{m_r} - (0, 2, 0)) = Rx(90°)^T (-1, -1, 3) = (-1, 3, 1),
    // with Rz(90°) (x, y, z) = (-y, x, z) and Rx(90°)^T (x, y, z) = (x, z, -y).
    let x_i = Point3::new(1.0, 2.0, 3.0);
    i.send(create_op("op-1", point_annotation(x_i, "round trip"))).await;
    let in_j = loop {
        if let Some(Out::Annotation(pb::AnnotationEvent { event: Some(pb::annotation_event::Event::Created(a)) })) =
            j.next_event().await.message
        {
            break point_of(&a);
        }
    };
    assert!(near(in_j, [-1.0, 3.0, 1.0]), "participant j got {in_j}");
    let in_vr = loop {
        if let Some(Out::Annotation(pb::AnnotationEvent { event: Some(pb::annotation_event::Event::Created(a)) })) =
            vr.next_event().await.message
        {
            break point_of(&a);
        }
    };
    assert!(near(in_vr, [-1.0, 1.0, 3.0]), "the VR user in m_r got {in_vr}");
    let ack = loop {
        if let Some(Out::AnnotationAck(a)) = i.next_event().await.message {
            break point_of(&a.annotation.expect("acked annotation"));
        }
    };
    assert!(near(ack, [1.0, 2.0, 3.0]), "the sender's acknowledgement is back in m_i: {ack}");
    let stored = h.annotations("i1").await;
    assert_eq!(stored.len(), 1);
    assert!(near(point_of(&stored[0]), [-1.0, 1.0, 3.0]), "stored in m_r: {:?}", stored[0].geometry);

    // The head at (1, 2, 3) in m_i, axes along m_i's. Its origin goes where the
    // point went; its x axis turns to +y in m_r (Rz) and to -z in m_j (Rx^T);
    // its y axis to -x in m_r, which Rx^T keeps.
    let head = Isometry3::translation(1.0, 2.0, 3.0);
    i.send(In::Pose(pb::PoseSample { head: Some(rigid("head", "m_i", &head)), ..Default::default() })).await;
    let got = loop {
        if let Some(Out::Poses(b)) = j.next().await.message
            && let Some(p) = b.poses.into_iter().find(|p| p.participant_id == "dev-i")
        {
            break p.pose.and_then(|p| p.head).expect("head");
        }
    };
    assert_eq!((got.from_frame.as_str(), got.to_frame.as_str()), ("head", "m_j"));
    let got = iso_of(&got);
    assert!(near(got.translation.vector.into(), [-1.0, 3.0, 1.0]), "head at {}", got.translation.vector);
    assert!((got.rotation * Vector3::x() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9, "{got:?}");
    assert!((got.rotation * Vector3::y() - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-9, "{got:?}");
    h.stop().await;
}
