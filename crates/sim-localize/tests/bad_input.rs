//! Bad input gets clear, typed errors that name the field.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use sim_geometry::Transform;
use sim_localize::{EncodedImage, Error, FeatureType, ImageFormat};

fn small() -> (sim_geometry::camera::PinholeCamera, sim_scene::Frame) {
    let cam = camera(160, 120, 60.0);
    let f = render(&cam, &orbit()[0], 0.0, 1);
    (cam, f)
}

#[test]
fn corrupt_and_empty_images_are_invalid() {
    let (cam, _) = small();
    for data in [vec![], b"\x89PNG\r\n\x1a\nnot really a png".to_vec(), vec![0xFF, 0xD8, 0xFF, 1, 2, 3]] {
        let img = EncodedImage { format: ImageFormat::Png, data };
        let e = engine().pinhole_view(ORB, "query", &img, &cam, Transform::identity()).unwrap_err();
        assert!(matches!(e, Error::Invalid(_)), "{e:?}");
        assert!(e.to_string().contains("query.image"), "{e}");
    }
}

#[test]
fn image_and_camera_size_mismatch_is_invalid() {
    let (mut cam, f) = small();
    (cam.width, cam.height) = (640, 480);
    let e = engine().pinhole_view(ORB, "query", &image(&f), &cam, Transform::identity()).unwrap_err();
    assert!(matches!(e, Error::Invalid(_)), "{e:?}");
    assert_eq!(e.to_string(), "query.image: image size 160x120 does not match camera 640x480");
}

#[test]
fn wrong_depth_size_is_invalid() {
    let (cam, _) = small();
    let mut v = rgbd_view(&cam, &orbit()[0], 1);
    (v.depth.width, v.depth.height) = (80, 60);
    v.depth.data.truncate(80 * 60 * 4);
    let e = engine().rgbd_anchor(ORB, "rgbd", &v).unwrap_err();
    assert!(matches!(e, Error::Invalid(_)), "{e:?}");
    assert!(e.to_string().contains("rgbd.depth: depth size 80x60 does not match image size 160x120"), "{e}");
}

#[test]
fn image_over_the_pixel_budget_is_too_large() {
    // A PNG header declaring 100000 x 100000 pixels (a decompression bomb).
    let mut data = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A, 0, 0, 0, 13, b'I', b'H', b'D', b'R'];
    data.extend_from_slice(&100_000u32.to_be_bytes());
    data.extend_from_slice(&100_000u32.to_be_bytes());
    data.extend_from_slice(&[8, 0, 0, 0, 0, 0, 0, 0, 0]);
    let img = EncodedImage { format: ImageFormat::Png, data };
    let cam = sim_geometry::camera::PinholeCamera::new(500.0, 500.0, 320.0, 240.0, 640, 480);
    let e = engine().pinhole_view(ORB, "query", &img, &cam, Transform::identity()).unwrap_err();
    assert!(matches!(e, Error::TooLarge(_)), "{e:?}");
    assert!(e.to_string().contains("pixel budget"), "{e}");
}

#[test]
fn missing_xfeat_model_is_reported_with_its_path() {
    let Err(e) = engine().extractors.get(FeatureType::XFeat) else { panic!("no model dir, yet XFeat loaded") };
    assert!(matches!(e, Error::ModelMissing(_)), "{e:?}");
    assert!(e.to_string().contains("/nonexistent-models/xfeat/xfeat.onnx"), "{e}");
}

#[test]
fn a_textureless_view_has_too_few_anchor_points() {
    // Looking at the sky: no keypoints with depth.
    let cam = camera(160, 120, 60.0);
    let up = turned(&orbit()[0], 0.0, -89.0);
    let mut v = rgbd_view(&cam, &up, 1);
    let f = render(&cam, &up, 0.0, 1);
    v.depth = depth_f32(&sim_scene::Frame { depth_m: vec![0.0; f.depth_m.len()], ..f });
    let e = engine().rgbd_anchor(ORB, "rgbd", &v).unwrap_err();
    assert!(matches!(e, Error::TooFewAnchorPoints { .. }), "{e:?}");
}
