//! Real panoramas (ZInD sample tour, 2048x1024 equirectangular JPEGs) as
//! cubemap query views. Skipped without the data unless CI=true.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use sim_localize::{EncodedImage, ImageFormat};

#[test]
fn real_panoramas_give_textured_cubemap_faces() {
    let Some(dir) = sim_data::find("zind_tour", "panos").unwrap() else {
        println!("skipped: no data");
        return;
    };
    let engine = engine();
    let mut side_textured = Vec::new();
    for name in [
        "floor_01_partial_room_09_pano_2.jpg",
        "floor_01_partial_room_06_pano_11.jpg",
        "floor_01_partial_room_15_pano_34.jpg",
    ] {
        let img =
            EncodedImage { format: ImageFormat::Jpeg, data: std::fs::read(dir.join("panos").join(name)).unwrap() };
        let (views, pano) = engine.panorama_views(ORB, "image", &img, 6, None).unwrap();
        let counts: Vec<usize> = views.iter().map(|v| v.features.len()).collect();
        println!(
            "{name}: {}x{}, 6 faces of {} px, ORB keypoints per face {counts:?}",
            pano.width,
            pano.height,
            pano.width / 4
        );
        assert_eq!((pano.width, pano.height), (2048, 1024));
        assert_eq!(views.len(), 6);
        side_textured.push(counts[..4].iter().filter(|&&c| c >= 200).count());
        // Every keypoint's bearing is a unit vector inside its face's 90° frustum (z >= 1/sqrt 3 at the corners).
        for v in &views {
            assert!(v.bearings.iter().all(|b| (b.norm() - 1.0).abs() < 1e-9 && b.z > 0.57));
        }
    }
    println!("side faces with >= 200 keypoints: {side_textured:?}");
    // Indoor side faces are mostly textured (a blank wall or window may not be).
    assert!(side_textured.iter().all(|&n| n >= 3), "{side_textured:?}");
}
