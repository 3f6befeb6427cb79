//! Bad input gets clear, typed errors (mapped to gRPC statuses).
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use nalgebra::Isometry3;
use sim_localization::{Error, validate};
use sim_proto::v1 as pb;
use tonic::Code;

const ORB: pb::FeatureType = pb::FeatureType::Orb;

fn code(e: Error) -> (Code, String) {
    let s: tonic::Status = e.into();
    (s.code(), s.message().to_string())
}

fn small() -> (sim_geometry::camera::PinholeCamera, sim_scene::Frame) {
    let cam = camera(160, 120, 60.0);
    let f = render(&cam, &orbit()[0], 0.0, 1);
    (cam, f)
}

#[test]
fn corrupt_and_empty_images_are_invalid_argument() {
    let (cam, _) = small();
    let k = intrinsics(&cam);
    for data in [vec![], b"\x89PNG\r\n\x1a\nnot really a png".to_vec(), vec![0xFF, 0xD8, 0xFF, 1, 2, 3]] {
        let img = pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data };
        let e = engine().pinhole_view(ORB, "query", Some(&img), Some(&k), Isometry3::identity()).unwrap_err();
        let (c, m) = code(e);
        assert_eq!(c, Code::InvalidArgument, "{m}");
        assert!(m.contains("query.image"), "{m}");
    }
}

#[test]
fn image_and_camera_size_mismatch_is_invalid_argument() {
    let (cam, f) = small();
    let mut k = intrinsics(&cam);
    k.width = 640;
    k.height = 480;
    let e = engine().pinhole_view(ORB, "query", image(&f).as_ref(), Some(&k), Isometry3::identity()).unwrap_err();
    let (c, m) = code(e);
    assert_eq!(c, Code::InvalidArgument);
    assert_eq!(m, "query.image: image size 160x120 does not match camera 640x480");
}

#[test]
fn wrong_depth_size_is_invalid_argument() {
    let (cam, _) = small();
    let mut v = rgbd_view(&cam, &orbit()[0], 1);
    let d = v.depth.as_mut().unwrap();
    d.width = 80;
    d.height = 60;
    d.data.truncate(80 * 60 * 4);
    let (c, m) = code(engine().rgbd_anchor(ORB, &v).unwrap_err());
    assert_eq!(c, Code::InvalidArgument);
    assert!(m.contains("depth size 80x60 does not match image size 160x120"), "{m}");
}

#[test]
fn nan_pose_is_rejected_by_validation() {
    let (cam, _) = small();
    let mut v = rgbd_view(&cam, &orbit()[0], 1);
    v.reference_pose.as_mut().unwrap().translation.as_mut().unwrap().x = f64::NAN;
    let r = pb::CreateAnchorRequest {
        parent: "sites/s/maps/m".into(),
        source: Some(pb::create_anchor_request::Source::Rgbd(v)),
        ..Default::default()
    };
    let (c, m) = code(validate::create_anchor(&r, 64 << 20).unwrap_err());
    assert_eq!(c, Code::InvalidArgument);
    assert!(m.contains("finite"), "{m}");
}

#[test]
fn image_over_the_pixel_budget_is_resource_exhausted() {
    // A PNG header declaring 100000 x 100000 pixels (a decompression bomb).
    let mut data = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A, 0, 0, 0, 13, b'I', b'H', b'D', b'R'];
    data.extend_from_slice(&100_000u32.to_be_bytes());
    data.extend_from_slice(&100_000u32.to_be_bytes());
    data.extend_from_slice(&[8, 0, 0, 0, 0, 0, 0, 0, 0]);
    let img = pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data };
    let k =
        pb::PinholeIntrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0, width: 640, height: 480, distortion: None };
    let (c, m) = code(engine().pinhole_view(ORB, "query", Some(&img), Some(&k), Isometry3::identity()).unwrap_err());
    assert_eq!(c, Code::ResourceExhausted, "{m}");
    assert!(m.contains("pixel budget"), "{m}");
}

#[test]
fn missing_xfeat_model_is_failed_precondition() {
    let Err(e) = engine().extractors.get(pb::FeatureType::Xfeat) else { panic!("no model dir, yet XFeat loaded") };
    let (c, m) = code(e);
    assert_eq!(c, Code::FailedPrecondition);
    assert!(m.contains("SIM_MODELS_DIR"), "{m}");
}

#[test]
fn a_textureless_view_has_too_few_anchor_points() {
    // Looking at the sky: no keypoints with depth -> FAILED_PRECONDITION.
    let cam = camera(160, 120, 60.0);
    let up = turned(&orbit()[0], 0.0, -89.0);
    let mut v = rgbd_view(&cam, &up, 1);
    let f = render(&cam, &up, 0.0, 1);
    v.depth = Some(depth_f32(&sim_scene::Frame { depth_m: vec![0.0; f.depth_m.len()], ..f }));
    let (c, m) = code(engine().rgbd_anchor(ORB, &v).unwrap_err());
    assert_eq!(c, Code::FailedPrecondition, "{m}");
}
