//! End-to-end tests of the session service: real gRPC servers on port 0 and
//! the real map store on a fresh PostgreSQL database (tests/support).

mod support;

use std::sync::Arc;
use std::time::Duration;

use nalgebra::{Isometry3, Point3, Vector3};
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_session::bus::InProcessBus;
use support::*;

use pb::ParticipantKind::{MrHeadset, Observer, VrHeadset};

fn bus() -> Arc<InProcessBus> {
    Arc::new(InProcessBus::new())
}

/// Waits for the ack of `op` and the created/updated event, in either order.
async fn ack_and_event(c: &mut Client, op: &str) -> (pb::Annotation, pb::JoinResponse) {
    let (mut ack, mut event) = (None, None);
    while ack.is_none() || event.is_none() {
        let r = c.next_event().await;
        match &r.message {
            Some(Out::AnnotationAck(a)) if a.operation_id == op => ack = a.annotation.clone(),
            Some(Out::Annotation(_)) => event = Some(r),
            Some(Out::Error(e)) => panic!("error for {op}: {e:?}"),
            _ => {}
        }
    }
    (ack.unwrap_or_default(), event.unwrap_or_default())
}

fn created(r: &pb::JoinResponse) -> pb::Annotation {
    match &r.message {
        Some(Out::Annotation(pb::AnnotationEvent { event: Some(pb::annotation_event::Event::Created(a)) })) => {
            a.clone()
        }
        other => panic!("expected a created event, got {other:?}"),
    }
}

async fn next_created(c: &mut Client) -> (pb::Annotation, u64) {
    loop {
        let r = c.next_event().await;
        if let Some(Out::Annotation(_)) = r.message {
            return (created(&r), r.seq);
        }
    }
}

#[tokio::test]
async fn late_join_snapshot_is_in_the_joiners_frame() {
    let h = Harness::start().await;
    let (url, _) = h.session(h.config(), bus()).await;
    let (mut mr, snap, _) = Client::join(&url, hello("i1", MrHeadset, "mr-1", "m_1", "a1")).await;
    assert!(snap.aligned && snap.participants.len() == 1 && snap.participant_id == "mr-1");

    let p1 = Point3::new(0.5, 1.5, -0.25);
    mr.send(create_op("op-1", point_annotation(p1, "spall"))).await;
    let (ack, _) = ack_and_event(&mut mr, "op-1").await;
    assert!((point_of(&ack) - p1).norm() < 1e-9, "ack is in the sender's frame");
    let head = Isometry3::new(Vector3::new(0.1, 0.2, 1.7), Vector3::new(0.0, 0.0, 0.4));
    mr.send(In::Pose(pb::PoseSample { head: Some(rigid("head", "m_1", &head)), ..Default::default() })).await;
    tokio::time::sleep(Duration::from_millis(200)).await;

    // A VR user working in m_r itself joins late: identity alignment.
    let (_vr, snap, seq) = Client::join(&url, hello("i1", VrHeadset, "vr-1", "m_r", "")).await;
    assert!(snap.aligned && seq > 0);
    let mut ids: Vec<_> = snap.participants.iter().map(|p| p.participant_id.clone()).collect();
    ids.sort();
    assert_eq!(ids, ["mr-1", "vr-1"]);
    assert_eq!(snap.annotations.len(), 1);
    assert!((point_of(&snap.annotations[0]) - a1() * p1).norm() < 1e-9);
    assert_eq!(snap.poses.len(), 1);
    let got = iso_of(snap.poses[0].pose.as_ref().and_then(|p| p.head.as_ref()).expect("head"));
    assert!(((a1() * head).translation.vector - got.translation.vector).norm() < 1e-9);
    assert_eq!(snap.poses[0].pose.as_ref().and_then(|p| p.head.as_ref()).map(|h| h.to_frame.as_str()), Some("m_r"));
    assert_eq!(snap.panoramas.len(), 1);

    // Unaligned participants get the roster but no spatial data.
    let (_obs, snap, _) = Client::join(&url, hello("i1", Observer, "obs-1", "somewhere", "")).await;
    assert!(!snap.aligned && snap.annotations.is_empty() && snap.poses.is_empty() && snap.panoramas.is_empty());
    assert_eq!(snap.participants.len(), 3);
    // Stored before it was broadcast, in m_r, as the caller: the session
    // forwarded the participant's principal, not an identity of its own.
    let stored = h.annotations("i1").await;
    assert_eq!(stored.len(), 1);
    assert_eq!(stored[0].author, "tokens/t1");
    assert!((point_of(&stored[0]) - a1() * p1).norm() < 1e-9);
    h.stop().await;
}

#[tokio::test]
async fn two_mr_devices_and_a_vr_user_see_one_point() {
    let h = Harness::start().await;
    let (url, _) = h.session(h.config(), bus()).await;
    let (mut mr1, _, _) = Client::join(&url, hello("i2", MrHeadset, "mr-1", "m_1", "a1")).await;
    let (mut mr2, _, _) = Client::join(&url, hello("i2", MrHeadset, "mr-2", "m_2", "a2")).await;
    let (mut vr, _, _) = Client::join(&url, hello("i2", VrHeadset, "vr-1", "m_r", "")).await;

    let p1 = Point3::new(2.0, -1.0, 0.75);
    mr1.send(create_op("op-x", point_annotation(p1, "crack"))).await;
    let (ack, ev1) = ack_and_event(&mut mr1, "op-x").await;
    let (in2, seq2) = next_created(&mut mr2).await;
    let (in_vr, seq_vr) = next_created(&mut vr).await;
    assert!(ev1.seq == seq2 && seq2 == seq_vr, "one seq for everyone");
    let physical = a1() * point_of(&ack);
    assert!((a2() * point_of(&in2) - physical).norm() < 1e-9);
    assert!((point_of(&in_vr) - physical).norm() < 1e-9);
    assert!((point_of(&created(&ev1)) - p1).norm() < 1e-9);
    assert!((physical - a1() * p1).norm() < 1e-9);
    // Stored in m_r.
    let stored = h.annotations("i2").await;
    assert_eq!(stored.len(), 1);
    assert!((point_of(&stored[0]) - physical).norm() < 1e-9);

    // A polygon from the VR user arrives in MR-2's frame.
    let ring: Vec<pb::Vector3> = [(0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (1.0, 1.0, 1.0)]
        .iter()
        .map(|(x, y, z)| pb::Vector3 { x: *x, y: *y, z: *z })
        .collect();
    let poly = pb::Annotation {
        geometry: Some(pb::annotation::Geometry::Boundary(pb::Polygon3 {
            frame: "m_r".into(),
            exterior: Some(pb::Ring3 { points: ring.clone() }),
            holes: vec![],
        })),
        ..Default::default()
    };
    vr.send(create_op("op-poly", poly)).await;
    let (a, _) = next_created(&mut mr2).await;
    let Some(pb::annotation::Geometry::Boundary(b)) = a.geometry else { panic!("boundary") };
    assert_eq!(b.frame, "m_2");
    let first = b.exterior.expect("ring").points[0];
    assert!((a2() * vec3(&first) - vec3(&ring[0])).norm() < 1e-9);
    h.stop().await;
}

#[tokio::test]
async fn reconnect_resumes_without_loss_or_duplicates() {
    let h = Harness::start().await;
    let (url, _) = h.session(h.config(), bus()).await;
    let (mut a, _, _) = Client::join(&url, hello("i3", MrHeadset, "mr-a", "m_1", "a1")).await;
    let (mut b, _, _) = Client::join(&url, hello("i3", MrHeadset, "mr-b", "m_2", "a2")).await;
    b.send(create_op("b-1", point_annotation(Point3::new(1.0, 0.0, 0.0), "one"))).await;
    let (first, last_seen) = next_created(&mut a).await;
    ack_and_event(&mut b, "b-1").await;
    drop(a); // connection lost

    for (i, op) in ["b-2", "b-3"].iter().enumerate() {
        b.send(create_op(op, point_annotation(Point3::new(2.0 + i as f64, 0.0, 0.0), op))).await;
        ack_and_event(&mut b, op).await;
    }
    let mut hi = hello("i3", MrHeadset, "mr-a", "m_1", "a1");
    hi.resume_after_seq = last_seen;
    let mut a = connect(&url, Some(principal(&[SITE]))).await.expect("connect");
    a.send(In::Hello(hi)).await;
    let missed = a.drain_events(Duration::from_millis(500)).await;
    let notes: Vec<_> = missed.iter().map(|r| created(r).notes).collect();
    assert_eq!(notes, ["b-2", "b-3"], "exactly the missed events, got {missed:?}");
    assert!(missed.iter().all(|r| r.seq > last_seen) && missed[0].seq < missed[1].seq);
    assert!(notes.iter().all(|n| *n != first.notes));
    // The replayed events are in a's frame.
    let p = point_of(&created(&missed[0]));
    assert!((a1() * p - a2() * Point3::new(2.0, 0.0, 0.0)).norm() < 1e-9);
    h.stop().await;
}

#[tokio::test]
async fn resume_beyond_the_replay_log_gets_a_snapshot() {
    let h = Harness::start().await;
    let mut config = h.config();
    config.replay_log = 2;
    let (url, _) = h.session(config, bus()).await;
    let (_b, snap, seq0) = Client::join(&url, hello("i4", VrHeadset, "vr-b", "m_r", "")).await;
    assert!(snap.annotations.is_empty());
    let mut b = _b;
    for op in ["o1", "o2", "o3", "o4"] {
        b.send(create_op(op, point_annotation(Point3::new(1.0, 1.0, 1.0), op))).await;
        ack_and_event(&mut b, op).await;
    }
    let mut hi = hello("i4", MrHeadset, "mr-a", "m_1", "a1");
    hi.resume_after_seq = seq0;
    let mut a = connect(&url, Some(principal(&[SITE]))).await.expect("connect");
    a.send(In::Hello(hi)).await;
    match a.next().await.message {
        Some(Out::Snapshot(s)) => assert_eq!(s.annotations.len(), 4),
        other => panic!("expected a snapshot, got {other:?}"),
    }
    h.stop().await;
}
