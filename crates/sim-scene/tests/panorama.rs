//! Equirectangular rendering: full coverage and exact range.

use approx::assert_relative_eq;
use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use sim_geometry::camera::Equirectangular;
use sim_scene::library::bridge_abutment_with;
use sim_scene::{NO_SURFACE, Quad, RenderOptions, SceneBuilder, Texture, render_equirect};

/// A closed 8 x 6 x 4 m room `[-4, 4] x [-3, 3] x [0, 4]`, one surface per face.
fn room() -> (sim_scene::Scene, Vec<u32>) {
    let mut b = SceneBuilder::new();
    let t = b.add_texture(Texture::procedural(1));
    let (lo, hi) = (Point3::new(-4.0, -3.0, 0.0), Point3::new(4.0, 3.0, 4.0));
    let e = hi - lo;
    let faces = [
        (lo, Vector3::new(e.x, 0.0, 0.0), Vector3::new(0.0, e.y, 0.0)),
        (Point3::new(lo.x, lo.y, hi.z), Vector3::new(e.x, 0.0, 0.0), Vector3::new(0.0, e.y, 0.0)),
        (lo, Vector3::new(e.x, 0.0, 0.0), Vector3::new(0.0, 0.0, e.z)),
        (Point3::new(lo.x, hi.y, lo.z), Vector3::new(e.x, 0.0, 0.0), Vector3::new(0.0, 0.0, e.z)),
        (lo, Vector3::new(0.0, e.y, 0.0), Vector3::new(0.0, 0.0, e.z)),
        (Point3::new(hi.x, lo.y, lo.z), Vector3::new(0.0, e.y, 0.0), Vector3::new(0.0, 0.0, e.z)),
    ];
    let ids = faces
        .iter()
        .enumerate()
        .map(|(i, (o, u, v))| {
            let q = Quad { origin: *o, edge_u: *u, edge_v: *v, tile_m: 1.0, subdivisions: 3 };
            b.add_quad(&format!("face{i}"), t, &q).expect("quad")
        })
        .collect();
    (b.build(), ids)
}

#[test]
fn panorama_covers_all_directions() {
    let (scene, ids) = room();
    let pano = Equirectangular::new(256, 128);
    let pose =
        Isometry3::from_parts(Translation3::new(0.5, -0.3, 1.6), UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9));
    let f = render_equirect(&scene, &pano, &pose, &RenderOptions::default());
    assert_eq!(f.rgb.len(), 256 * 128 * 3);
    assert!(f.surface_id.iter().all(|&s| s != NO_SURFACE), "every direction hits the closed room");
    for id in &ids {
        assert!(f.count_surface(*id) > 100, "face {id} visible");
    }
    // Range is exact: distance from the centre to the hit on an axis-aligned face.
    let c = Point3::from(pose.translation.vector);
    for (i, &d) in f.depth_m.iter().enumerate().step_by(37) {
        let px = Point2::new((i % 256) as f64, (i / 256) as f64);
        let dir = pose.rotation * pano.pixel_to_bearing(&px).into_inner();
        let t = [
            (-4.0 - c.x) / dir.x,
            (4.0 - c.x) / dir.x,
            (-3.0 - c.y) / dir.y,
            (3.0 - c.y) / dir.y,
            (0.0 - c.z) / dir.z,
            (4.0 - c.z) / dir.z,
        ]
        .into_iter()
        .filter(|t| *t > 0.0)
        .fold(f64::INFINITY, f64::min);
        assert_relative_eq!(f64::from(d), t, epsilon = 1e-5, max_relative = 1e-6);
    }
}

#[test]
fn bridge_panorama_sees_sky_ground_and_fiducials() {
    let b = bridge_abutment_with(&sim_scene::library::BridgeConfig { use_photos: false, ..Default::default() })
        .expect("scene");
    let pano = Equirectangular::new(1024, 512);
    let pose =
        sim_scene::look_at(&Point3::new(5.0, -3.0, 1.6), &Point3::new(10.0, 0.0, 1.6), &Vector3::z()).expect("pose");
    let f = render_equirect(&b.scene, &pano, &pose, &RenderOptions::default());
    assert!(f.count_surface(NO_SURFACE) > 0, "open sky");
    for id in [b.ground_id, b.abutment_id, b.pier_id, b.deck_id, b.spalling.surface_id] {
        assert!(f.count_surface(id) > 0, "surface {id} visible");
    }
    // The fiducial on the pier's -x face projects onto its own pixels.
    let fid = &b.fiducials[1];
    let local = pose.inverse_transform_point(&fid.center_world);
    let px = pano.bearing_to_pixel(&local.coords).expect("bearing");
    assert_eq!(f.surface_at(px.x.round() as u32, px.y.round() as u32), Some(fid.surface_id));
}
