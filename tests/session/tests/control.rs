//! Session tests: slow clients, robot control, refusals, malformed messages,
//! version conflicts, and fan-out between replicas (in-process and NATS),
//! against the real map store (tests/support).

mod support;

use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_session::bus::{Bus, InProcessBus};
use support::*;
use tonic::Code;

use pb::ParticipantKind::{MrHeadset, Robot, VrHeadset};

fn bus() -> Arc<InProcessBus> {
    Arc::new(InProcessBus::new())
}

fn head_pose(x: f64) -> In {
    let iso = Isometry3::new(Vector3::new(x, 0.0, 1.6), Vector3::zeros());
    let hand = Isometry3::new(Vector3::new(x, 0.3, 1.2), Vector3::new(0.1, 0.2, 0.3));
    In::Pose(pb::PoseSample {
        head: Some(rigid("head", "m_1", &iso)),
        left_hand: Some(rigid("left_hand", "m_1", &hand)),
        right_hand: Some(rigid("right_hand", "m_1", &hand)),
        ..Default::default()
    })
}

#[tokio::test]
async fn a_stalled_client_does_not_delay_others() {
    let h = Harness::start().await;
    let mut config = h.config();
    config.outbox_events = 8;
    let (url, stats) = h.session(config, bus()).await;
    let (mr, _, _) = Client::join(&url, hello("i1", MrHeadset, "mr-1", "m_1", "a1")).await;
    let (mut vr, _, _) = Client::join(&url, hello("i1", VrHeadset, "vr-1", "m_r", "")).await;
    // Joins and never reads again.
    let (_stalled, _, _) = Client::join(&url, hello("i1", VrHeadset, "vr-stalled", "m_r", "")).await;

    let started = Instant::now();
    // Enough bytes to fill the stalled client's HTTP/2 windows several times.
    const N: usize = 12_000;
    for i in 0..N {
        mr.send(head_pose(i as f64)).await;
    }
    mr.send(create_op("after-flood", point_annotation(Point3::new(0.0, 0.0, 0.0), "x"))).await;
    // The reader sees the newest pose and the annotation promptly.
    let mut last_x = -1.0;
    let mut got_event = false;
    while !(got_event && last_x == (N - 1) as f64) {
        let r = vr.next().await;
        match r.message {
            Some(Out::Poses(b)) => {
                for p in b.poses {
                    let head = p.pose.and_then(|p| p.head).expect("head");
                    let x = (a1().inverse() * iso_of(&head)).translation.vector.x;
                    assert!(x.round() >= last_x, "poses of one sender never go back in time");
                    last_x = x.round();
                }
            }
            Some(Out::Annotation(_)) => got_event = true,
            _ => {}
        }
    }
    let elapsed = started.elapsed();
    assert!(elapsed < Duration::from_secs(30), "took {elapsed:?}");
    for op in 0..20 {
        mr.send(create_op(&format!("more-{op}"), point_annotation(Point3::new(0.0, 0.0, 0.0), "y"))).await;
    }
    let events = vr.drain_events(Duration::from_millis(500)).await;
    assert!(events.iter().filter(|e| matches!(e.message, Some(Out::Annotation(_)))).count() == 20);
    println!(
        "stall: {N} poses in {elapsed:?}, coalesced {} delivered {} resyncs {}",
        stats.coalesced_poses(),
        stats.delivered_poses(),
        stats.resyncs()
    );
    assert!(stats.coalesced_poses() > 0, "the stalled client's slot coalesced poses");
    h.stop().await;
}

#[tokio::test]
async fn robot_target_round_trip() {
    let h = Harness::start().await;
    let (url, _) = h.session(h.config(), bus()).await;
    let (mut robot, _, _) = Client::join(&url, hello("i5", Robot, "bot-1", "odom", "robot")).await;
    let (mut mr, _, _) = Client::join(&url, hello("i5", MrHeadset, "mr-1", "m_1", "a1")).await;
    let (mut vr, _, _) = Client::join(&url, hello("i5", VrHeadset, "vr-1", "m_r", "")).await;

    let y =
        Isometry3::from_parts(Vector3::new(1.0, 2.0, 0.5).into(), UnitQuaternion::from_euler_angles(0.2, -0.1, 1.0));
    let target = |id: &str, dof: pb::RobotDof| {
        In::RobotTarget(pb::RobotTarget {
            target_id: id.into(),
            robot: "bot-1".into(),
            pose: Some(rigid("drone", "m_1", &y)),
            dof: dof as i32,
        })
    };
    mr.send(target("t-6", pb::RobotDof::Full6)).await;
    let got = loop {
        if let Some(Out::RobotTarget(t)) = robot.next_event().await.message {
            break t;
        }
    };
    assert_eq!(got.target_id, "t-6");
    let pose = got.pose.expect("pose");
    assert_eq!((pose.from_frame.as_str(), pose.to_frame.as_str()), ("drone", "odom"));
    let expected = a_robot().inverse() * a1() * y;
    let diff = expected.inverse() * iso_of(&pose);
    assert!(diff.translation.vector.norm() < 1e-9 && diff.rotation.angle() < 1e-9);

    mr.send(target("t-3", pb::RobotDof::Planar3)).await;
    let got = loop {
        if let Some(Out::RobotTarget(t)) = robot.next_event().await.message {
            break t;
        }
    };
    // In m_r (z up) the planar target lies on z = 0 with only a yaw.
    let in_ref = a_robot() * iso_of(got.pose.as_ref().expect("pose"));
    let full = a1() * y;
    assert!(in_ref.translation.vector.z.abs() < 1e-9);
    assert!((in_ref.translation.vector.xy() - full.translation.vector.xy()).norm() < 1e-9);
    let (roll, pitch, _) = in_ref.rotation.euler_angles();
    assert!(roll.abs() < 1e-9 && pitch.abs() < 1e-9);

    robot
        .send(In::RobotStatus(pb::RobotStatus {
            target_id: "t-3".into(),
            state: pb::RobotTargetState::Reached as i32,
            message: String::new(),
        }))
        .await;
    for c in [&mut mr, &mut vr] {
        let s = loop {
            if let Some(Out::RobotStatus(s)) = c.next_event().await.message {
                break s;
            }
        };
        assert_eq!((s.target_id.as_str(), s.state), ("t-3", pb::RobotTargetState::Reached as i32));
    }
    // Only robots report status; targets only go to robots.
    mr.send(In::RobotStatus(pb::RobotStatus { target_id: "t".into(), state: 3, message: String::new() })).await;
    assert_eq!(mr.error().await.code, Code::PermissionDenied as i32);
    let mut bad =
        pb::RobotTarget { target_id: "t-x".into(), robot: "vr-1".into(), pose: Some(rigid("d", "m_1", &y)), dof: 1 };
    mr.send(In::RobotTarget(bad.clone())).await;
    let e = mr.error().await;
    assert_eq!((e.code, e.operation_id.as_str()), (Code::FailedPrecondition as i32, "t-x"));
    bad.robot = "bot-1".into();
    bad.dof = 42;
    mr.send(In::RobotTarget(bad)).await;
    assert_eq!(mr.error().await.code, Code::InvalidArgument as i32);
    h.stop().await;
}

#[tokio::test]
async fn principal_without_the_site_is_refused() {
    let h = Harness::start().await;
    let (url, _) = h.session(h.config(), bus()).await;
    let c = connect(&url, Some(principal(&["other-site"]))).await.expect("stream opens");
    c.send(In::Hello(hello("i1", MrHeadset, "mr-1", "m_1", "a1"))).await;
    let mut c = c;
    match tokio::time::timeout(Duration::from_secs(5), c.rx.message()).await {
        Ok(Err(status)) => assert_eq!(status.code(), Code::PermissionDenied),
        other => panic!("expected PERMISSION_DENIED, got {other:?}"),
    }
    // No signed principal at all.
    match connect(&url, None).await {
        Err(status) => assert_eq!(status.code(), Code::Unauthenticated),
        Ok(_) => panic!("unsigned call accepted"),
    }
    h.stop().await;
}

#[tokio::test]
async fn malformed_messages_get_errors_and_the_stream_stays_usable() {
    let h = Harness::start().await;
    let (url, _) = h.session(h.config(), bus()).await;
    let mut c = connect(&url, Some(principal(&[SITE]))).await.expect("connect");
    c.send(head_pose(0.0)).await;
    assert_eq!(c.error().await.code, Code::InvalidArgument as i32, "no hello first");
    let mut bad = hello("i6", MrHeadset, "mr-1", "m_1", "a1");
    bad.kind = 99;
    c.send(In::Hello(bad)).await;
    assert_eq!(c.error().await.code, Code::InvalidArgument as i32, "unknown enum value");
    c.send(In::Hello(hello("i6", MrHeadset, "mr-1", "m_1", "a1"))).await;
    assert!(matches!(c.next().await.message, Some(Out::Snapshot(_))));

    let mut t = rigid("head", "m_1", &Isometry3::identity());
    t.rotation = Some(pb::Quaternion { w: 1.0, x: 0.5, y: 0.0, z: 0.0 });
    c.send(In::Pose(pb::PoseSample { head: Some(t.clone()), ..Default::default() })).await;
    assert_eq!(c.error().await.code, Code::InvalidArgument as i32, "non-unit quaternion");
    t.rotation = Some(pb::Quaternion { w: 1.0, x: 0.0, y: 0.0, z: 0.0 });
    t.translation = Some(pb::Vector3 { x: f64::NAN, y: 0.0, z: 0.0 });
    c.send(In::Pose(pb::PoseSample { head: Some(t), ..Default::default() })).await;
    assert_eq!(c.error().await.code, Code::InvalidArgument as i32, "NaN");
    c.send(create_op("nan-op", point_annotation(Point3::new(f64::NAN, 0.0, 0.0), ""))).await;
    let e = c.error().await;
    assert_eq!((e.code, e.operation_id.as_str()), (Code::InvalidArgument as i32, "nan-op"));
    c.tx.send(pb::JoinRequest { message: None }).await.expect("send");
    assert_eq!(c.error().await.code, Code::InvalidArgument as i32, "empty message");
    c.send(In::Hello(hello("i6", MrHeadset, "mr-1", "m_1", "a1"))).await;
    assert_eq!(c.error().await.code, Code::FailedPrecondition as i32, "second hello");

    // Still usable.
    c.send(create_op("ok-op", point_annotation(Point3::new(1.0, 2.0, 3.0), "fine"))).await;
    loop {
        match c.next_event().await.message {
            Some(Out::AnnotationAck(a)) if a.operation_id == "ok-op" => break,
            Some(Out::Error(e)) => panic!("{e:?}"),
            _ => {}
        }
    }
    h.stop().await;
}

#[tokio::test]
async fn stale_versions_abort_and_retries_are_idempotent() {
    let h = Harness::start().await;
    let (url, _) = h.session(h.config(), bus()).await;
    let (mut c, _, _) = Client::join(&url, hello("i7", MrHeadset, "mr-1", "m_1", "a1")).await;
    let a = point_annotation(Point3::new(1.0, 0.0, 0.0), "v1");
    c.send(create_op("same-op", a.clone())).await;
    c.send(create_op("same-op", a)).await;
    let events = c.drain_events(Duration::from_millis(400)).await;
    let acks: Vec<_> = events
        .iter()
        .filter_map(|r| match &r.message {
            Some(Out::AnnotationAck(a)) => a.annotation.clone(),
            _ => None,
        })
        .collect();
    let created = events.iter().filter(|r| matches!(r.message, Some(Out::Annotation(_)))).count();
    assert_eq!((acks.len(), created, h.annotations("i7").await.len()), (2, 1, 1), "{events:?}");
    let stored = acks[0].clone();
    assert_eq!(acks[1].name, stored.name);

    let update = |version: i64, notes: &str| {
        In::Annotation(pb::AnnotationOperation {
            operation_id: format!("upd-{version}-{notes}"),
            operation: Some(pb::annotation_operation::Operation::Update(pb::AnnotationUpdate {
                annotation: Some(pb::Annotation {
                    name: stored.name.clone(),
                    version,
                    notes: notes.into(),
                    ..Default::default()
                }),
                update_paths: vec!["notes".into()],
            })),
        })
    };
    c.send(update(1, "v2")).await;
    loop {
        if let Some(Out::AnnotationAck(a)) = c.next_event().await.message {
            assert_eq!(a.annotation.map(|a| a.version), Some(2));
            break;
        }
    }
    c.send(update(1, "stale")).await;
    let e = loop {
        if let Some(Out::Error(e)) = c.next_event().await.message {
            break e;
        }
    };
    assert_eq!((e.code, e.current_version, e.operation_id.as_str()), (Code::Aborted as i32, 2, "upd-1-stale"));
    h.stop().await;
}

#[tokio::test]
async fn replicas_on_one_bus_share_events_and_seqs() {
    let h = Harness::start().await;
    let shared: Arc<dyn Bus> = bus();
    let (url_a, _) = h.session(h.config(), shared.clone()).await;
    let (url_b, _) = h.session(h.config(), shared).await;
    fan_out_across(&url_a, &url_b, "i8").await;
    h.stop().await;
}

/// MR on replica A, VR on replica B: the VR user sees MR's join, pose and
/// annotation, with the seq MR saw.
async fn fan_out_across(url_a: &str, url_b: &str, insp: &str) {
    let (mut mr, _, _) = Client::join(url_a, hello(insp, MrHeadset, "mr-1", "m_1", "a1")).await;
    let (mut vr, snap, _) = Client::join(url_b, hello(insp, VrHeadset, "vr-1", "m_r", "")).await;
    assert!(snap.participants.iter().any(|p| p.participant_id == "mr-1"), "roster crosses replicas: {snap:?}");
    let p = Point3::new(0.1, 0.2, 0.3);
    mr.send(create_op("x-op", point_annotation(p, "cross"))).await;
    let seq_mr = loop {
        let r = mr.next_event().await;
        if let Some(Out::Annotation(_)) = r.message {
            break r.seq;
        }
    };
    let (seq_vr, point) = loop {
        let r = vr.next_event().await;
        if let Some(Out::Annotation(pb::AnnotationEvent { event: Some(pb::annotation_event::Event::Created(a)) })) =
            &r.message
        {
            break (r.seq, point_of(a));
        }
    };
    assert_eq!(seq_mr, seq_vr);
    assert!((point - a1() * p).norm() < 1e-9);
    mr.send(head_pose(3.0)).await;
    loop {
        if let Some(Out::Poses(b)) = vr.next().await.message {
            assert_eq!(b.poses.len(), 1);
            assert_eq!(b.poses[0].participant_id, "mr-1");
            break;
        }
    }
}

#[tokio::test]
async fn replicas_over_nats_jetstream() {
    let url = std::env::var(sim_kit::env::TEST_NATS_URL).unwrap_or_else(|_| "nats://127.0.0.1:4222".into());
    // A prefix of its own per run: other deployments (CI's, other test runs)
    // on the same server are invisible to it, and it to them.
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let prefix = format!("t{}-{nanos}", std::process::id());
    assert!(
        sim_session::nats::NatsBus::connect_with_prefix(&url, 64, "bad.prefix").await.is_err(),
        "a dot would split the subject"
    );
    let bus_a = match sim_session::nats::NatsBus::connect_with_prefix(&url, 64, &prefix).await {
        Ok(b) => b,
        // scripts/setup.sh starts `nats-server -js`; CI must not skip this.
        Err(e) if std::env::var("CI").is_ok_and(|v| v == "true") => {
            panic!("no NATS server at {url} under CI=true: {e}")
        }
        Err(_) => {
            eprintln!("skipped: no NATS server at {url}");
            return;
        }
    };
    let bus_b = sim_session::nats::NatsBus::connect_with_prefix(&url, 64, &prefix).await.expect("second connection");
    let h = Harness::start().await;
    // A fresh inspection (and so JetStream stream) per run.
    let id = format!("n{}", std::process::id());
    h.create_inspection(&id).await;
    let (url_a, _) = h.session(h.config(), Arc::new(bus_a)).await;
    let (url_b, _) = h.session(h.config(), Arc::new(bus_b)).await;
    fan_out_across(&url_a, &url_b, &id).await;
    h.stop().await;
}
