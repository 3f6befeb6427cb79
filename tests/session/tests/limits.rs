//! Fan-out amplification (issue 13, finding 7): strings a participant sends
//! that the session copies to every receiver are bounded; a 1 MiB frame name
//! is refused on the stream, naming the field, with a short message.

mod support;

use nalgebra::Isometry3;
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use support::*;
use tonic::Code;

use pb::ParticipantKind::{MrHeadset, Robot, VrHeadset};

fn pose(from: &str, to: &str) -> In {
    In::Pose(pb::PoseSample { head: Some(rigid(from, to, &Isometry3::identity())), ..Default::default() })
}

/// The next in-stream error, skipping roster events.
async fn first_error(c: &mut Client) -> pb::SessionError {
    loop {
        if let Some(Out::Error(e)) = c.next_event().await.message {
            return e;
        }
    }
}

#[tokio::test]
async fn long_frame_names_are_refused_before_fan_out() {
    let h = Harness::start().await;
    let (url, _) = h.session(h.config(), std::sync::Arc::new(sim_session::bus::InProcessBus::new())).await;
    let (_robot, _, _) = Client::join(&url, hello("i6", Robot, "bot-1", "odom", "robot")).await;
    let (mut mr, _, _) = Client::join(&url, hello("i6", MrHeadset, "mr-1", "m_1", "a1")).await;
    let (mut vr, _, _) = Client::join(&url, hello("i6", VrHeadset, "vr-1", "m_r", "")).await;
    let huge = "f".repeat(1 << 20);
    mr.send(pose(&huge, "m_1")).await;
    let e = first_error(&mut mr).await;
    assert_eq!(e.code, Code::InvalidArgument as i32, "{}", &e.message[..e.message.len().min(300)]);
    assert!(e.message.contains("head.from_frame"), "{}", &e.message[..e.message.len().min(300)]);
    assert!(e.message.len() < 300, "message of {} bytes", e.message.len());
    let target = pb::RobotTarget {
        target_id: "t-1".into(),
        robot: "bot-1".into(),
        pose: Some(rigid(&huge, "m_1", &Isometry3::identity())),
        dof: pb::RobotDof::Full6 as i32,
    };
    mr.send(In::RobotTarget(target)).await;
    let e = first_error(&mut mr).await;
    assert_eq!((e.code, e.operation_id.as_str()), (Code::InvalidArgument as i32, "t-1"));
    assert!(e.message.contains("robot_target.pose.from_frame"), "{}", &e.message[..e.message.len().min(300)]);
    // Nothing reached vr-1; a normal pose does.
    mr.send(pose("head", "m_1")).await;
    let batch = loop {
        if let Some(Out::Poses(b)) = vr.next().await.message {
            break b;
        }
    };
    let p = batch.poses.iter().find(|p| p.participant_id == "mr-1").expect("mr-1's pose");
    assert_eq!(p.pose.as_ref().and_then(|s| s.head.as_ref()).map(|t| t.from_frame.as_str()), Some("head"));
    assert_eq!(batch.poses.len(), 1, "only the valid pose was sent");
    h.stop().await;
}
