//! Wrong intrinsics over gRPC (issue 16 item 1): a query whose focal length
//! is doubled is INTRINSICS_MISMATCH with the focal length the matches
//! support, not a confident pose metres off; a head-on view of a flat wall
//! is LOCALIZED with a lowered confidence and says why.
#![allow(clippy::unwrap_used)]

mod common;

use common::stack::Stack;
use common::*;
use nalgebra::{Isometry3, Point3, Vector3};
use sim_kit::convert::rigid;
use sim_proto::v1 as pb;

async fn anchor(s: &mut Stack, id: &str, cam: &sim_geometry::camera::PinholeCamera, pose: &Isometry3<f64>) {
    let req = pb::CreateAnchorRequest {
        parent: s.map.clone(),
        anchor_id: id.into(),
        source: Some(pb::create_anchor_request::Source::Rgbd(rgbd_view(cam, pose, 0))),
        ..Default::default()
    };
    s.loc.create_anchor(req).await.unwrap();
}

fn ask(map: &str, f: &sim_scene::Frame, cam: &sim_geometry::camera::PinholeCamera, k: f64) -> pb::LocalizeRequest {
    let given = sim_geometry::camera::PinholeCamera { fx: cam.fx * k, fy: cam.fy * k, ..*cam };
    pb::LocalizeRequest {
        map: map.into(),
        image: image(f),
        camera: Some(intrinsics(&given)),
        local_pose: pose_pb("c_q", "m_q", &Isometry3::identity()),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_doubled_focal_length_is_an_intrinsics_mismatch() {
    let mut s = Stack::start(40_000_000).await;
    let cam = camera(512, 384, 60.0);
    let poses = orbit();
    anchor(&mut s, "a0", &cam, &poses[0]).await;
    let q = render(&cam, &poses[1], 0.0, 5);

    let r = s.loc.localize(ask(&s.map, &q, &cam, 1.0)).await.unwrap().into_inner();
    println!("right focal: {} conf {} {:?}", r.message, r.confidence, r.intrinsics_check);
    assert_eq!(r.verdict, pb::LocalizationVerdict::Localized as i32, "{}", r.message);
    assert_eq!(r.confidence, 1.0);
    let c = r.intrinsics_check.unwrap();
    assert!(c.observable && (c.estimated_focal_px / cam.fx - 1.0).abs() < 0.03, "{c:?}");
    assert!(cm(&rigid("q", r.query_pose.as_ref()).unwrap().iso, &poses[1]).0 < 2.0);

    let r = s.loc.localize(ask(&s.map, &q, &cam, 2.0)).await.unwrap().into_inner();
    println!("focal x2: {:?} {}", r.failure(), r.message);
    assert_eq!(r.verdict, pb::LocalizationVerdict::NotLocalized as i32, "{}", r.message);
    assert_eq!(r.failure, pb::LocalizationFailure::IntrinsicsMismatch as i32, "{}", r.message);
    assert!(r.query_pose.is_none() && r.alignment.is_none());
    let c = r.intrinsics_check.unwrap();
    assert!((c.given_focal_px / cam.fx - 2.0).abs() < 1e-9, "{c:?}");
    assert!((c.estimated_focal_px / cam.fx - 1.0).abs() < 0.05, "{c:?}");
    assert!(r.message.contains("focal length"), "{}", r.message);
    assert_eq!(r.confidence, 0.0);
    s.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_flat_wall_seen_head_on_lowers_the_confidence_and_says_so() {
    let mut s = Stack::start(40_000_000).await;
    let cam = camera(320, 240, 60.0);
    let look =
        |x: f64, y: f64| sim_scene::look_at(&Point3::new(x, y, 1.5), &Point3::new(0.0, y, 1.5), &Vector3::z()).unwrap();
    // The abutment's front face (x = 0): anchors 3 m away, the query 2 m away, nothing else in view.
    anchor(&mut s, "w0", &cam, &look(3.0, -2.0)).await;
    let q_pose = look(2.0, -2.2);
    let q = render(&cam, &q_pose, 0.0, 8);
    let r = s.loc.localize(ask(&s.map, &q, &cam, 1.0)).await.unwrap().into_inner();
    println!("flat wall: {:?} conf {} {:?}: {}", r.verdict(), r.confidence, r.intrinsics_check, r.message);
    assert_eq!(r.verdict, pb::LocalizationVerdict::Localized as i32, "{}", r.message);
    let c = r.intrinsics_check.unwrap();
    assert!(!c.observable, "{c:?}");
    assert!(r.confidence < 1.0 && r.confidence > 0.0);
    assert!(r.message.contains("too planar to check the focal length"), "{}", r.message);
    assert!(cm(&rigid("q", r.query_pose.as_ref()).unwrap().iso, &q_pose).0 < 3.0);
    s.finish().await;
}
