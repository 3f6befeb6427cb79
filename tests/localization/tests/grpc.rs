//! The service over gRPC against the real map store on a fresh PostgreSQL
//! database: anchors, SSL with a stored alignment, loop closure.
#![allow(clippy::unwrap_used)]

mod common;

use common::stack::Stack;
use common::*;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use sim_kit::convert::rigid;
use sim_proto::v1 as pb;
use tonic::Code;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn anchors_ssl_alignment_and_loop_closure_through_the_map_store() {
    let mut s = Stack::start(40_000_000).await;
    let map = s.map.clone();

    // The 1x1 PNG of the end-to-end platform test.
    let png1 = vec![
        0x89, 0x50, 0x4E, 0x47, 0x0D, 0x0A, 0x1A, 0x0A, 0, 0, 0, 13, 0x49, 0x48, 0x44, 0x52, 0, 0, 0, 1, 0, 0, 0, 1, 8,
        0, 0, 0, 0, 0x3A, 0x7E, 0x9B, 0x55, 0, 0, 0, 10, 0x49, 0x44, 0x41, 0x54, 0x78, 0x9C, 0x63, 0x60, 0, 0, 0, 2, 0,
        1, 0x48, 0xAF, 0xA4, 0x71, 0, 0, 0, 0, 0x49, 0x45, 0x4E, 0x44, 0xAE, 0x42, 0x60, 0x82,
    ];
    let tiny = pb::LocalizeRequest {
        map: "sites/s1/maps/nope".into(),
        device_id: "hl2".into(),
        image: Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: png1 }),
        camera: Some(pb::PinholeIntrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
            distortion: None,
        }),
        local_pose: pose_pb("c_q", "m_q", &Isometry3::identity()),
        ..Default::default()
    };
    let e = s.loc.localize(tiny).await.unwrap_err();
    println!("1x1 PNG: {:?} {:?}", e.code(), e.message());
    assert_eq!(e.code(), Code::InvalidArgument);
    assert_eq!(e.message(), "query.image: image size 1x1 does not match camera 640x480");

    let cam = camera(512, 384, 60.0);
    let poses = orbit();
    let req = pb::CreateAnchorRequest {
        parent: map.clone(),
        anchor_id: "a0".into(),
        request_id: "r-a0".into(),
        source: Some(pb::create_anchor_request::Source::Rgbd(rgbd_view(&cam, &poses[0], 0))),
        ..Default::default()
    };
    let anchor = s.loc.create_anchor(req).await.unwrap().into_inner();
    assert_eq!(anchor.name, "sites/s1/maps/m1/anchors/a0");
    assert_eq!(anchor.feature_type, pb::FeatureType::Orb as i32);
    assert!(anchor.keypoint_count >= 100, "{}", anchor.keypoint_count);

    // The device's local map is offset from the reference map.
    let mq_from_mr =
        Isometry3::from_parts(Translation3::new(2.0, -1.0, 0.3), UnitQuaternion::from_euler_angles(0.0, 0.1, 0.8));
    let local = mq_from_mr * poses[1];
    let q = render(&cam, &poses[1], 0.0, 5);
    let req = pb::LocalizeRequest {
        map: map.clone(),
        device_id: "hl2".into(),
        image: image(&q),
        camera: Some(intrinsics(&cam)),
        local_pose: pose_pb("c_q", "m_q", &local),
        ..Default::default()
    };
    let r = s.loc.localize(req).await.unwrap().into_inner();
    assert_eq!(r.verdict, pb::LocalizationVerdict::Localized as i32, "{}", r.message);
    let qp = rigid("q", r.query_pose.as_ref()).unwrap();
    assert_eq!((qp.from_frame.as_str(), qp.to_frame.as_str()), ("c_q", "m_r"));
    let (dt, dr) = cm(&qp.iso, &poses[1]);
    println!("gRPC SSL: {} inliers, err {dt:.2} cm {dr:.3} deg -> {}", r.inlier_count, r.alignment_name);
    assert!(dt < 2.0 && dr < 1.0);
    let al = rigid("a", r.alignment.as_ref()).unwrap();
    assert_eq!((al.from_frame.as_str(), al.to_frame.as_str()), ("m_q", "m_r"));
    assert!(cm(&al.iso, &mq_from_mr.inverse()).0 < 3.0);
    assert!(r.alignment_name.starts_with("sites/s1/alignments/"), "{}", r.alignment_name);
    assert_eq!(r.anchors_used, vec![anchor.name.clone()]);

    // Loop closure: the anchor moves by 0.5 m along x in the reference map.
    let shift = Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.0), UnitQuaternion::identity());
    let upd = pb::UpdateReferencePosesRequest {
        map: map.clone(),
        updates: vec![pb::AnchorPoseUpdate {
            anchor: anchor.name.clone(),
            reference_pose: pose_pb("c_r", "m_r", &(shift * poses[0])),
        }],
    };
    let u = s.loc.update_reference_poses(upd).await.unwrap().into_inner();
    assert_eq!(u.anchors.len(), 1);
    assert_eq!(u.recomputed_alignments.len(), 1);
    let new = &u.recomputed_alignments[0];
    let old_id = r.alignment_name.rsplit('/').next().unwrap();
    assert_eq!(new.name, format!("sites/s1/alignments/{old_id}-lc1"));
    let t_new = rigid("t", new.transform.as_ref()).unwrap().iso;
    let (dt, dr) = cm(&t_new, &(shift * al.iso));
    println!("recomputed alignment vs shift * old: {dt:.4} cm {dr:.5} deg");
    assert!(dt < 1e-3 && dr < 1e-4);
    // Localizing again now sees the moved anchor (new version, not the cached one).
    let req = pb::LocalizeRequest {
        map: map.clone(),
        image: image(&q),
        camera: Some(intrinsics(&cam)),
        local_pose: pose_pb("c_q", "m_q", &local),
        ..Default::default()
    };
    let r2 = s.loc.localize(req).await.unwrap().into_inner();
    let qp2 = rigid("q", r2.query_pose.as_ref()).unwrap().iso;
    assert!(cm(&qp2, &(shift * poses[1])).0 < 2.0);
    assert!(r2.alignment_name.is_empty(), "no device id, nothing stored");
    // A second loop closure recomputes only the newest revision.
    let upd = pb::UpdateReferencePosesRequest {
        map: map.clone(),
        updates: vec![pb::AnchorPoseUpdate {
            anchor: anchor.name.clone(),
            reference_pose: pose_pb("c_r", "m_r", &poses[0]),
        }],
    };
    let u2 = s.loc.update_reference_poses(upd).await.unwrap().into_inner();
    assert_eq!(u2.recomputed_alignments.len(), 1);
    assert!(u2.recomputed_alignments[0].name.ends_with("-lc2"));
    assert!(cm(&rigid("t", u2.recomputed_alignments[0].transform.as_ref()).unwrap().iso, &al.iso).0 < 1e-3);

    s.finish().await;
}
