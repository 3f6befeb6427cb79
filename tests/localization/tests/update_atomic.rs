//! Loop closure is all or nothing (issue 16 item 9): a batch with an unknown
//! anchor or the same anchor twice changes nothing, neither the anchors nor
//! the alignments; a valid batch moves the anchors and recomputes.
#![allow(clippy::unwrap_used)]

mod common;

use common::stack::Stack;
use common::*;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use sim_kit::convert::rigid;
use sim_proto::v1 as pb;
use tonic::Code;

async fn anchor(s: &mut Stack, id: &str, pose: &Isometry3<f64>) -> pb::Anchor {
    let cam = camera(320, 240, 60.0);
    let req = pb::CreateAnchorRequest {
        parent: s.map.clone(),
        anchor_id: id.into(),
        source: Some(pb::create_anchor_request::Source::Rgbd(rgbd_view(&cam, pose, 0))),
        ..Default::default()
    };
    s.loc.create_anchor(req).await.unwrap().into_inner()
}

/// An alignment of device `hl2` that used `a` (the query 1 m in front of it).
async fn alignment(s: &mut Stack, a: &pb::Anchor) -> pb::Alignment {
    let q_in_a = Isometry3::translation(0.0, 0.0, -1.0);
    let map_from_a = rigid("a", a.reference_pose.as_ref()).unwrap().iso;
    let local = Isometry3::from_parts(Translation3::new(1.0, 2.0, 0.0), UnitQuaternion::from_euler_angles(0., 0., 0.3));
    let transform = map_from_a * q_in_a * local.inverse();
    let al = pb::Alignment {
        map: s.map.clone(),
        device_id: "hl2".into(),
        transform: pose_pb("m_q", "m_r", &transform),
        query_local_pose: pose_pb("c_q", "m_q", &local),
        observations: vec![pb::AnchorObservation {
            anchor: a.name.clone(),
            query_in_anchor: pose_pb("c_q", "c_r", &q_in_a),
            inlier_count: 100,
        }],
        inlier_count: 100,
        reprojection_rms_px: 0.5,
        ..Default::default()
    };
    let req = pb::CreateAlignmentRequest {
        parent: "sites/s1".into(),
        alignment: Some(al),
        alignment_id: "al1".into(),
        request_id: String::new(),
    };
    s.store.create_alignment(req).await.unwrap().into_inner()
}

async fn alignments(s: &mut Stack) -> Vec<String> {
    let req = pb::ListAlignmentsRequest { parent: "sites/s1".into(), page_size: 100, ..Default::default() };
    let mut v: Vec<_> = s.store.list_alignments(req).await.unwrap().into_inner().alignments;
    v.sort_by(|a, b| a.name.cmp(&b.name));
    v.into_iter().map(|a| a.name).collect()
}

async fn get(s: &mut Stack, name: &str) -> pb::Anchor {
    let req = pb::GetAnchorRequest { name: name.into(), view: pb::AnchorView::Basic as i32 };
    s.store.get_anchor(req).await.unwrap().into_inner()
}

fn update(anchor: &str, pose: &Isometry3<f64>) -> pb::AnchorPoseUpdate {
    pb::AnchorPoseUpdate { anchor: anchor.into(), reference_pose: pose_pb("c_r", "m_r", pose) }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_batch_with_a_bad_update_changes_nothing() {
    let mut s = Stack::start(40_000_000).await;
    let poses = orbit();
    let a0 = anchor(&mut s, "a0", &poses[0]).await;
    let al = alignment(&mut s, &a0).await;
    assert_eq!(alignments(&mut s).await, vec![al.name.clone()]);
    let moved = Isometry3::translation(0.5, 0.0, 0.0) * poses[0];

    // [a valid update of an anchor the alignment uses, an unknown anchor]: NOT_FOUND, nothing moved.
    let req = pb::UpdateReferencePosesRequest {
        map: s.map.clone(),
        updates: vec![update(&a0.name, &moved), update(&format!("{}/anchors/ghost", s.map), &moved)],
    };
    let e = s.loc.update_reference_poses(req).await.unwrap_err();
    println!("unknown anchor: {:?} {}", e.code(), e.message());
    assert_eq!(e.code(), Code::NotFound, "{}", e.message());
    assert!(e.message().contains("ghost"), "{}", e.message());
    let now = get(&mut s, &a0.name).await;
    assert_eq!(now.version, a0.version, "the valid anchor was moved anyway");
    assert_eq!(now.reference_pose, a0.reference_pose);
    assert_eq!(alignments(&mut s).await, vec![al.name.clone()]);

    // The same anchor twice: INVALID_ARGUMENT naming the repeated entry, nothing applied.
    let req = pb::UpdateReferencePosesRequest {
        map: s.map.clone(),
        updates: vec![update(&a0.name, &moved), update(&a0.name, &poses[1])],
    };
    let e = s.loc.update_reference_poses(req).await.unwrap_err();
    println!("duplicate anchor: {:?} {}", e.code(), e.message());
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().starts_with("updates[1].anchor:") && e.message().contains("updates[0]"), "{}", e.message());
    assert_eq!(get(&mut s, &a0.name).await.version, a0.version);
    assert_eq!(alignments(&mut s).await, vec![al.name.clone()]);

    // A valid batch: the anchor moves once and the alignment is recomputed (Eq. 4.3).
    let req = pb::UpdateReferencePosesRequest { map: s.map.clone(), updates: vec![update(&a0.name, &moved)] };
    let u = s.loc.update_reference_poses(req).await.unwrap().into_inner();
    assert_eq!(u.anchors.len(), 1);
    assert_eq!(u.anchors[0].version, a0.version + 1);
    assert_eq!(u.recomputed_alignments.len(), 1);
    assert_eq!(alignments(&mut s).await, vec![al.name.clone(), format!("{}-lc1", al.name)]);
    let old = rigid("t", al.transform.as_ref()).unwrap().iso;
    let new = rigid("t", u.recomputed_alignments[0].transform.as_ref()).unwrap().iso;
    let shift = Isometry3::translation(0.5, 0.0, 0.0);
    assert!(cm(&new, &(shift * old)).0 < 1e-6);
    s.finish().await;
}
