//! Real panoramas (ZInD sample tour, 2048x1024 equirectangular JPEGs):
//! panorama-to-panorama localization through gRPC (the cubemap faces of real
//! panoramas are tested in sim-localize). Skipped without the data unless CI=true.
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
use sim_localize::view::render_face;
use sim_proto::v1 as pb;

fn zind_dir() -> Option<PathBuf> {
    let dir = sim_data::find("zind_tour", "panos").unwrap();
    if dir.is_none() {
        println!("skipped: no data");
    }
    dir.map(|d| d.join("panos"))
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
        let m = render_face(face, &px, &pano).unwrap();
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
        let a = s.loc.create_anchor(req).await.unwrap().into_inner();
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
    let out = s.loc.localize_panorama(req).await.unwrap().into_inner();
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
