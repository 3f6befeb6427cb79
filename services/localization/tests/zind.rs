//! Real panoramas (ZInD sample tour, 2048x1024 equirectangular JPEGs): cubemap
//! and panorama-to-panorama plumbing through gRPC. Skipped without the data
//! unless CI=true.
//!
//! ZInD's annotated poses are annotation-grade, not 6-DoF truth: a 2D floor
//! plan position and a yaw from manual alignment of each room's layout to the
//! floor plan, no roll or pitch (panoramas are assumed upright), no stated
//! uncertainty, and one camera height for every panorama of the tour
//! (normalised layout height 1 x layout scale x 3.55 m per unit = 1.435 m for
//! all 32). They cannot grade a localization to centimetres, so this test does
//! not use them: it builds its truth from the real image itself. Anchors are
//! the 4 side faces of panorama A with points on a sphere of radius 3 m around
//! A's centre; panorama B is A turned by a known yaw (a column shift of the
//! equirectangular image, an exact rotation about the vertical axis, with
//! cubemap faces resampled from different pixels, since the shift is not a
//! multiple of 90°). Localizing B must give that rotation and no translation
//! (every anchor point lies on a ray through A's centre).
#![allow(clippy::unwrap_used)]

mod common;

use std::path::PathBuf;

use common::stack::Stack;
use common::*;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use opencv::prelude::*;
use sim_features::ColorMode;
use sim_geometry::camera::Equirectangular;
use sim_geometry::cubemap::{CubemapSpec, cubemap_faces};
use sim_kit::convert::rigid;
use sim_localization::panorama;
use sim_proto::v1 as pb;

fn zind_dir() -> Option<PathBuf> {
    let base = std::env::var_os("SIM_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")));
    let dir = base.join("zind_tour").join("panos");
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(std::env::var("CI").as_deref() != Ok("true"), "CI=true but no data at {}", dir.display());
    println!("skipped: no data ({} not found)", dir.display());
    None
}

fn png_grey(px: &[u8], w: u32, h: u32) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut e = png::Encoder::new(&mut out, w, h);
        e.set_color(png::ColorType::Grayscale);
        e.set_depth(png::BitDepth::Eight);
        e.write_header().unwrap().write_image_data(px).unwrap();
    }
    out
}

fn grey_pano(path: &std::path::Path) -> (Vec<u8>, u32, u32) {
    let m = sim_features::decode(&std::fs::read(path).unwrap(), ColorMode::Grey, 40_000_000).unwrap();
    (m.data_bytes().unwrap().to_vec(), m.cols() as u32, m.rows() as u32)
}

#[test]
fn real_panoramas_give_textured_cubemap_faces() {
    let Some(dir) = zind_dir() else { return };
    let engine = engine();
    let mut side_textured = Vec::new();
    for name in [
        "floor_01_partial_room_09_pano_2.jpg",
        "floor_01_partial_room_06_pano_11.jpg",
        "floor_01_partial_room_15_pano_34.jpg",
    ] {
        let data = std::fs::read(dir.join(name)).unwrap();
        let img = pb::EncodedImage { encoding: pb::ImageEncoding::Jpeg as i32, data };
        let (views, pano) = panorama::views(&engine, pb::FeatureType::Orb, &img, 6, 0).unwrap();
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_panorama_turned_by_a_known_yaw_localizes_against_its_own_faces() {
    let Some(dir) = zind_dir() else { return };
    let mut s = Stack::start(40_000_000).await;
    let (px, w, h) = grey_pano(&dir.join("floor_01_partial_room_15_pano_34.jpg"));
    let pano = Equirectangular::new(w, h);
    // Anchors: the 4 side faces of A (A's frame = the map frame), points on a 3 m sphere.
    let radius = 3.0;
    let faces = cubemap_faces(&CubemapSpec { faces: 4, face_size: 512, fov_deg: 90.0 });
    for (i, face) in faces.iter().enumerate() {
        let m = panorama::render_face(face, &px, &pano).unwrap();
        let cam = &face.camera;
        let depth: Vec<f32> = (0..cam.height)
            .flat_map(|j| (0..cam.width).map(move |i| (i, j)))
            .map(|(i, j)| (radius * cam.unproject(&nalgebra::Point2::new(f64::from(i), f64::from(j))).z) as f32)
            .collect();
        let pose =
            Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_rotation_matrix(&face.rotation));
        let view = pb::RgbdView {
            image: Some(pb::EncodedImage {
                encoding: pb::ImageEncoding::Png as i32,
                data: png_grey(m.data_bytes().unwrap(), cam.width, cam.height),
            }),
            depth: Some(pb::DepthImage {
                encoding: pb::DepthEncoding::RawF32Le as i32,
                data: depth.iter().flat_map(|d| d.to_le_bytes()).collect(),
                width: cam.width,
                height: cam.height,
                units_per_metre: 0.0,
            }),
            camera: Some(intrinsics(cam)),
            reference_pose: pose_pb("c_r", "m_r", &pose),
        };
        let req = pb::CreateAnchorRequest {
            parent: s.map.clone(),
            anchor_id: format!("face{i}"),
            source: Some(pb::create_anchor_request::Source::Rgbd(view)),
            ..Default::default()
        };
        let r = s.req(req);
        let a = s.loc.create_anchor(r).await.unwrap().into_inner();
        println!("anchor {} ({}): {} keypoints", a.name, face.name, a.keypoint_count);
    }
    // B = A turned: B(u) = A(u - shift), i.e. bearings d_B = R_y(delta) d_A with
    // delta = 2 pi shift / W (longitude = atan2(x, z)), so T_B^A = R_y(-delta).
    let shift = 421usize; // 74.0°
    let wu = w as usize;
    let turned_px: Vec<u8> = (0..h as usize)
        .flat_map(|r| (0..wu).map(move |c| (r, c)))
        .map(|(r, c)| px[r * wu + (c + wu - shift) % wu])
        .collect();
    let delta = std::f64::consts::TAU * shift as f64 / f64::from(w);
    let truth =
        Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -delta));
    let req = pb::LocalizePanoramaRequest {
        map: s.map.clone(),
        image: Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: png_grey(&turned_px, w, h) }),
        cubemap_faces: 4,
        face_size: 512,
        panorama_id: "zind-turned".into(),
        ..Default::default()
    };
    let r = s.req(req);
    let out = s.loc.localize_panorama(r).await.unwrap().into_inner();
    let res = out.result.unwrap();
    assert_eq!(res.verdict, pb::LocalizationVerdict::Localized as i32, "{}", res.message);
    let est = rigid("q", res.query_pose.as_ref()).unwrap().iso;
    let (dt, dr) = cm(&est, &truth);
    println!(
        "turned by {:.2}°: {} inliers of {} matches over {} anchors, err {dt:.2} cm {dr:.3}° (relative to 3 m points), stored as {}",
        delta.to_degrees(),
        res.inlier_count,
        res.match_count,
        res.anchors_used.len(),
        out.panorama.as_ref().map_or("-", |p| p.name.as_str())
    );
    assert!(dt < 1.5 && dr < 0.3, "{dt} cm {dr} deg");
    assert!(res.anchors_used.len() >= 3, "{:?}", res.anchors_used);
    s.finish().await;
}
