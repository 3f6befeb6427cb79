//! The position hint selects anchors by what their points show, not by where
//! their reference camera stood (issue 16 item 4), and an empty candidate set
//! says which filter emptied it.
#![allow(clippy::unwrap_used)]

mod common;

use common::stack::Stack;
use common::*;
use nalgebra::{Isometry3, Point3, Vector3};
use sim_kit::convert::rigid;
use sim_proto::v1 as pb;

fn hint(p: &Isometry3<f64>, r: f64) -> Option<pb::PositionHint> {
    let t = p.translation.vector;
    Some(pb::PositionHint { position: Some(pb::Vector3 { x: t.x, y: t.y, z: t.z }), radius_m: r })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_hint_near_the_surface_keeps_anchors_whose_camera_stood_farther_away() {
    let mut s = Stack::start(40_000_000).await;
    let cam = camera(512, 384, 60.0);
    let poses = orbit();
    let req = pb::CreateAnchorRequest {
        parent: s.map.clone(),
        anchor_id: "a0".into(),
        source: Some(pb::create_anchor_request::Source::Rgbd(rgbd_view(&cam, &poses[0], 0))),
        ..Default::default()
    };
    let a0 = s.loc.create_anchor(req).await.unwrap().into_inner();
    // A headset 1.2 m closer to the pier than the orbit, looking at it: the
    // anchor's camera is ~1.3 m from it, outside the hint's 1 m radius.
    let q_pose = poses[1] * Isometry3::translation(0.0, 0.0, 1.2);
    let anchor_cam = poses[0].translation.vector;
    let gap = (q_pose.translation.vector - anchor_cam).norm();
    assert!(gap > 1.0, "{gap}");
    let q = render(&cam, &q_pose, 0.0, 3);
    let mut ask = async |h: Option<pb::PositionHint>| {
        let req = pb::LocalizeRequest {
            map: s.map.clone(),
            image: image(&q),
            camera: Some(intrinsics(&cam)),
            local_pose: pose_pb("c_q", "m_q", &Isometry3::identity()),
            position_hint: h,
            ..Default::default()
        };
        s.loc.localize(req).await.unwrap().into_inner()
    };
    let r = ask(hint(&q_pose, 1.0)).await;
    println!("hint at the headset ({gap:.2} m from the anchor camera): {} {:?}", r.message, r.anchors_used);
    assert_eq!(r.verdict, pb::LocalizationVerdict::Localized as i32, "{}", r.message);
    assert_eq!(r.anchors_used, vec![a0.name.clone()]);
    let (dt, dr) = cm(&rigid("q", r.query_pose.as_ref()).unwrap().iso, &q_pose);
    println!("pose error {dt:.1} cm {dr:.2} deg");
    // (a 1.4x scale change to the one anchor, a mostly planar view: cm-level, not mm)
    assert!(dt < 10.0 && dr < 2.0, "{dt} cm {dr} deg");

    // A second anchor of the abutment's front face (x = 0, facing +x), then a
    // hint behind that wall: the wall anchor shows surfaces facing away from
    // it, the pier anchor's points are out of reach; the message names both.
    let look =
        |x: f64, y: f64| sim_scene::look_at(&Point3::new(x, y, 1.5), &Point3::new(0.0, y, 1.5), &Vector3::z()).unwrap();
    let req = pb::CreateAnchorRequest {
        parent: s.map.clone(),
        anchor_id: "w0".into(),
        source: Some(pb::create_anchor_request::Source::Rgbd(rgbd_view(&cam, &look(3.0, -2.0), 1))),
        ..Default::default()
    };
    s.loc.create_anchor(req).await.unwrap();
    let mut ask = async |h: Option<pb::PositionHint>| {
        let req = pb::LocalizeRequest {
            map: s.map.clone(),
            image: image(&q),
            camera: Some(intrinsics(&cam)),
            local_pose: pose_pb("c_q", "m_q", &Isometry3::identity()),
            position_hint: h,
            ..Default::default()
        };
        s.loc.localize(req).await.unwrap().into_inner()
    };
    let r = ask(hint(&Isometry3::translation(-5.0, -2.0, 1.6), 1.0)).await;
    println!("hint behind the abutment wall: {}", r.message);
    assert_eq!(r.failure, pb::LocalizationFailure::NoCandidateAnchors as i32, "{}", r.message);
    assert!(r.message.contains("1 show surfaces that face away from the hint"), "{}", r.message);
    assert!(r.message.contains("1 have their points more than 10 m (reach)"), "{}", r.message);
    // Far away: out of reach, and the message says so.
    let r = ask(hint(&Isometry3::translation(100.0, 100.0, 0.0), 5.0)).await;
    println!("hint far away: {}", r.message);
    assert_eq!(r.failure, pb::LocalizationFailure::NoCandidateAnchors as i32, "{}", r.message);
    assert!(r.message.contains("2 have their points more than 10 m (reach)"), "{}", r.message);
    assert!(!r.message.contains("no anchors of this feature type"), "{}", r.message);
    s.finish().await;
}
