//! Ground truth of the library scenes and the trajectory helper.

use approx::assert_relative_eq;
use nalgebra::{Point2, Point3, Vector3};
use sim_geometry::area::shoelace_area;
use sim_geometry::camera::PinholeCamera;
use sim_scene::library::{BridgeConfig, BridgeScene, bridge_abutment_with, fronto_parallel_pose, star_polygon};
use sim_scene::render::project_world;
use sim_scene::{RenderOptions, render_pinhole};

fn bridge(subdivisions: u32) -> BridgeScene {
    bridge_abutment_with(&BridgeConfig { subdivisions, use_photos: false, seed: 7 }).expect("scene")
}

#[test]
fn bridge_ground_truth_is_consistent() {
    let b = bridge(8);
    assert_eq!(b.scene.mesh().len(), 50 * 64);
    assert_eq!(b.fiducials.len(), 4);
    for f in &b.fiducials {
        let c = &f.corners_world;
        for i in 0..4 {
            assert_relative_eq!((c[(i + 1) % 4] - c[i]).norm(), 0.2, epsilon = 1e-12);
            assert_relative_eq!((c[i] - f.center_world).dot(&f.normal), 0.0, epsilon = 1e-12);
        }
        // ArUco order: TL, TR, BR, BL seen from the front => clockwise about -normal.
        let turn = (c[1] - c[0]).cross(&(c[2] - c[1]));
        assert!(turn.dot(&f.normal) < 0.0);
        assert!(c[0].z > c[3].z, "top corners above bottom ones");
        let pose = fronto_parallel_pose(&f.center_world, &f.normal, 1.5).expect("pose");
        let cam = PinholeCamera::new(600.0, 600.0, 319.5, 239.5, 640, 480);
        let frame = render_pinhole(&b.scene, &cam, &pose, &RenderOptions::default());
        assert_eq!(frame.surface_at(320, 240), Some(f.surface_id), "fiducial {} at image centre", f.marker_id);
        let tl = project_world(&cam, &pose, &c[0]).expect("front");
        let br = project_world(&cam, &pose, &c[2]).expect("front");
        assert!(tl.x < br.x && tl.y < br.y, "TL is up-left in the image");
        assert_relative_eq!(br.x - tl.x, 0.2 * 600.0 / 1.5, epsilon = 1e-6);
    }
    let s = &b.spalling;
    assert_eq!(s.parent_surface_id, b.abutment_id);
    assert_relative_eq!(s.area_m2, shoelace_area(&s.polygon).abs(), epsilon = 1e-15);
    assert!(s.area_m2 > 0.3 && s.area_m2 < 0.8 * std::f64::consts::PI * 0.25, "area {}", s.area_m2);
    let names: Vec<&str> = b.scene.surfaces().iter().map(|s| s.name.as_str()).collect();
    assert!(names.contains(&"pier") && names.contains(&"spalling") && names.contains(&"fiducial-2"));
}

#[test]
fn trajectory_looks_at_the_pier() {
    let b = bridge(4);
    let cam = PinholeCamera::new(300.0, 300.0, 159.5, 119.5, 320, 240);
    let poses = b.trajectory(8);
    assert_eq!(poses.len(), 8);
    for p in &poses {
        let f = render_pinhole(&b.scene, &cam, p, &RenderOptions::default());
        let id = f.surface_at(160, 120).expect("inside");
        assert!(id == b.pier_id || b.fiducials.iter().any(|f| f.surface_id == id), "centre shows {id}");
        let eye = Point3::from(p.translation.vector);
        assert_relative_eq!((eye.xy() - b.pier_center.xy()).norm(), 5.0, epsilon = 1e-9);
        // Image "down" is world -z.
        assert!((p.rotation * Vector3::y()).z < -0.99);
    }
}

#[test]
fn star_polygons_are_deterministic_and_star_shaped() {
    let a = star_polygon(1.0, 30, 3);
    assert_eq!(a, star_polygon(1.0, 30, 3));
    assert_ne!(a, star_polygon(1.0, 30, 4));
    let angles: Vec<f64> = a.iter().map(|p| p.y.atan2(p.x).rem_euclid(std::f64::consts::TAU)).collect();
    assert!(angles.windows(2).all(|w| w[0] < w[1]), "monotone angles => simple polygon");
    assert!(a.iter().all(|p| (p - Point2::origin()).norm() <= 1.0));
}
