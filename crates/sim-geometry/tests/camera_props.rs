//! Camera models: projection round trips, distortion inversion, equirect, cubemap coverage.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use approx::assert_relative_eq;
use nalgebra::{Point2, Point3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use sim_geometry::camera::{Distortion, Equirectangular, PinholeCamera};
use sim_geometry::cubemap::{CubemapSpec, cubemap_faces, face_for_bearing, remap_table};
use sim_geometry::frames::Transform;
use sim_geometry::{CamQuery, MapQuery};

fn cam(d: Distortion) -> PinholeCamera {
    PinholeCamera { fx: 600.0, fy: 610.0, cx: 319.5, cy: 239.5, width: 640, height: 480, distortion: d }
}

fn typical_distortion() -> Distortion {
    Distortion { k1: -0.28, k2: 0.07, p1: 0.0012, p2: -0.0009, k3: -0.008 }
}

proptest! {
    #[test]
    fn project_unproject_round_trip(x in -0.5f64..0.5, y in -0.4f64..0.4, z in 0.2f64..50.0, strong in any::<bool>()) {
        let d = if strong { typical_distortion() } else { Distortion { k1: 0.1, k2: -0.02, p1: 0.0005, p2: 0.0003, k3: 0.0 } };
        let c = cam(d);
        let p = Point3::new(x * z, y * z, z);
        let px = c.project(&p).unwrap();
        let b = c.unproject(&px);
        let expect = p.coords.normalize();
        prop_assert!((b.into_inner() - expect).norm() < 1e-10, "{:?} vs {:?}", b, expect);
        // Pixel round trip: project(unproject(px)) == px.
        let px2 = c.project(&Point3::from(b.into_inner())).unwrap();
        prop_assert!((px2 - px).norm() < 1e-8);
    }

    #[test]
    fn undistort_inverts_distort(x in -0.55f64..0.55, y in -0.45f64..0.45) {
        let d = typical_distortion();
        let p = Point2::new(x, y);
        let u = d.undistort_normalized(&d.distort(&p));
        prop_assert!((u - p).norm() < 1e-12, "{:?} vs {:?}", u, p);
    }

    #[test]
    fn equirect_round_trip(u in 0.0f64..2047.0, v in 0.0f64..1023.0) {
        let e = Equirectangular::new(2048, 1024);
        let b = e.pixel_to_bearing(&Point2::new(u, v));
        let p = e.bearing_to_pixel(&b).unwrap();
        prop_assert!((p.x - u).abs() < 1e-8 && (p.y - v).abs() < 1e-8);
    }

    #[test]
    fn six_face_cubemap_covers_sphere(x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0) {
        let d = Vector3::new(x, y, z);
        prop_assume!(d.norm() > 1e-6);
        let faces = cubemap_faces(&CubemapSpec { faces: 6, face_size: 256, fov_deg: 90.0 });
        prop_assert!(face_for_bearing(&faces, &d).is_some(), "bearing {:?} not covered", d);
    }

    #[test]
    fn four_face_cubemap_covers_horizon_band(lon in -std::f64::consts::PI..std::f64::consts::PI, lat in -0.6f64..0.6) {
        // 4 side faces with 90° fov cover |lat| <= atan(cos 45°) ≈ 35.26° everywhere.
        let d = Vector3::new(lat.cos() * lon.sin(), lat.sin(), lat.cos() * lon.cos());
        let faces = cubemap_faces(&CubemapSpec { faces: 4, face_size: 128, fov_deg: 90.0 });
        prop_assert!(face_for_bearing(&faces, &d).is_some());
    }
}

#[test]
fn axis_conventions() {
    let e = Equirectangular::new(360, 180);
    // Image centre looks along +z; right quarter along +x; top row up (-y).
    assert_relative_eq!(e.pixel_to_bearing(&Point2::new(179.5, 89.5)).into_inner(), Vector3::z(), epsilon = 1e-12);
    assert_relative_eq!(e.pixel_to_bearing(&Point2::new(269.5, 89.5)).into_inner(), Vector3::x(), epsilon = 1e-12);
    assert!(e.pixel_to_bearing(&Point2::new(10.0, 0.0)).y < -0.99);
    let c = cam(Distortion::NONE);
    assert!(c.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    assert!(c.project(&Point3::new(0.0, 0.0, 0.0)).is_none());
    assert_relative_eq!(c.project(&Point3::new(0.0, 0.0, 3.0)).unwrap(), Point2::new(319.5, 239.5));
    assert!(c.contains(&Point2::new(-0.5, -0.5)) && !c.contains(&Point2::new(639.5, 10.0)));
    let k = c.k_matrix();
    assert_eq!(k[(0, 0)], 600.0);
    assert_eq!(k[(1, 2)], 239.5);
}

#[test]
fn ray_through_pixel_and_projection_matrix() {
    let c = cam(typical_distortion());
    let pose: Transform<MapQuery, CamQuery> =
        Transform::from_parts(UnitQuaternion::from_euler_angles(0.1, -0.3, 0.7), Vector3::new(1.0, 2.0, 3.0));
    let px = Point2::new(100.0, 400.0);
    let ray = c.ray_through_pixel(&pose, &px);
    let world = ray.at(4.0);
    let back = c.project(&pose.inverse().transform_point(&world)).unwrap();
    assert!((back - px).norm() < 1e-8);
    assert_relative_eq!(ray.dir.norm(), 1.0, epsilon = 1e-12);
    // P = K[R|t] agrees with project() for an undistorted camera.
    let c0 = cam(Distortion::NONE);
    let p = c0.projection_matrix(&pose.inverse());
    let h = p * world.to_homogeneous();
    let pp = c0.project(&pose.inverse().transform_point(&world)).unwrap();
    assert_relative_eq!(Point2::new(h.x / h.z, h.y / h.z), pp, epsilon = 1e-9);
}

#[test]
fn remap_table_points_back_to_face_bearing() {
    let faces = cubemap_faces(&CubemapSpec { faces: 6, face_size: 32, fov_deg: 90.0 });
    let pano = Equirectangular::new(512, 256);
    for f in &faces {
        let t = remap_table(f, &pano);
        assert_eq!(t.len(), 32 * 32);
        for (k, &(u, v)) in t.iter().enumerate().step_by(37) {
            let d = pano.pixel_to_bearing(&Point2::new(f64::from(u), f64::from(v)));
            let px = f.project_bearing(&d).expect("remapped bearing lands in its face");
            let (i, j) = ((k % 32) as f64, (k / 32) as f64);
            assert!((px.x - i).abs() < 1e-2 && (px.y - j).abs() < 1e-2, "{} {k}: {px:?}", f.name);
        }
    }
}
