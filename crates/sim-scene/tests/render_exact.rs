//! Exactness of pinhole renders: depth, surface ids, fiducial corners, spalling area.

use approx::assert_relative_eq;
use nalgebra::{Point2, Point3, Vector3};
use sim_geometry::camera::{Distortion, PinholeCamera};
use sim_scene::library::{WallScene, fronto_parallel_pose, spalling_wall};
use sim_scene::render::{pixel_ray, project_world};
use sim_scene::{NO_SURFACE, RenderOptions, look_at, render_pinhole};

fn wall() -> WallScene {
    match spalling_wall(3, false) {
        Ok(w) => w,
        Err(e) => panic!("wall scene: {e}"),
    }
}

fn cam() -> PinholeCamera {
    PinholeCamera::new(500.0, 500.0, 319.5, 239.5, 640, 480)
}

fn distorted_cam() -> PinholeCamera {
    let mut c = PinholeCamera::new(520.9, 521.0, 325.1, 249.7, 640, 480);
    c.distortion = Distortion { k1: 0.05, k2: -0.02, p1: 0.001, p2: -0.0005, k3: 0.0 };
    c
}

#[test]
fn fronto_parallel_depth_equals_plane_distance() {
    let w = wall();
    let pose = fronto_parallel_pose(&Point3::new(0.0, 0.0, 1.5), &Vector3::x(), 4.0).expect("pose");
    let f = render_pinhole(&w.scene, &cam(), &pose, &RenderOptions::default());
    let mut n = 0;
    for (i, &id) in f.surface_id.iter().enumerate() {
        if id == w.wall_id || id == w.spalling.surface_id {
            assert!((f64::from(f.depth_m[i]) - 4.0).abs() < 1e-6, "pixel {i}: {}", f.depth_m[i]);
            n += 1;
        }
    }
    assert!(n > 100_000, "wall covers {n} pixels");
}

#[test]
fn oblique_depth_matches_analytic_plane_intersection() {
    let w = wall();
    for camera in [cam(), distorted_cam()] {
        let pose = look_at(&Point3::new(3.0, 2.5, 1.2), &Point3::new(0.0, -0.5, 1.6), &Vector3::z()).expect("pose");
        let f = render_pinhole(&w.scene, &camera, &pose, &RenderOptions::default());
        let mut checked = 0;
        for y in (0..camera.height).step_by(7) {
            for x in (0..camera.width).step_by(7) {
                if f.surface_at(x, y) != Some(w.wall_id) {
                    continue;
                }
                let px = Point2::new(f64::from(x), f64::from(y));
                let ray = pixel_ray(&camera, &pose, &px);
                // Plane x = 0: t = -o.x / d.x; z-depth = t * (unit camera bearing).z.
                let t = -ray.origin.x / ray.dir.x;
                let z = t * camera.unproject(&px).z;
                assert_relative_eq!(f64::from(f.depth_at(x, y).expect("in image")), z, epsilon = 1e-6);
                let hit = w.scene.trace(&ray, 1e3, false).expect("hit");
                assert_relative_eq!(hit.hit.t, t, epsilon = 1e-9);
                // The hit re-projects onto the pixel centre (project/unproject consistency).
                let back = project_world(&camera, &pose, &hit.point).expect("in front");
                assert!((back - px).norm() < 1e-6, "reprojection {back} vs {px}");
                checked += 1;
            }
        }
        assert!(checked > 1000, "checked {checked}");
    }
}

#[test]
fn surface_ids_are_correct() {
    let w = wall();
    let camera = cam();
    let pose = look_at(&Point3::new(5.0, 0.0, 2.5), &Point3::new(0.0, 0.0, 1.2), &Vector3::z()).expect("pose");
    let f = render_pinhole(&w.scene, &camera, &pose, &RenderOptions::default());
    let id_at = |p: Point3<f64>| {
        let px = project_world(&camera, &pose, &p).expect("visible");
        f.surface_at(px.x.round() as u32, px.y.round() as u32).expect("inside image")
    };
    assert_eq!(id_at(w.spalling.frame.origin), w.spalling.surface_id);
    for fid in &w.fiducials {
        assert_eq!(id_at(fid.center_world), fid.surface_id);
    }
    assert_eq!(id_at(Point3::new(0.0, 2.5, 2.5)), w.wall_id);
    assert_eq!(id_at(Point3::new(2.0, 0.0, 0.0)), w.ground_id);
    assert_eq!(f.surface_at(320, 0), Some(NO_SURFACE), "sky above the wall");
    assert_eq!(f.depth_at(320, 0), Some(0.0));
    // Every id in the frame is a known surface (or none).
    assert!(f.surface_id.iter().all(|&s| s == NO_SURFACE || w.scene.surface(s).is_some()));
}

#[test]
fn fiducial_corners_project_onto_rendered_corners() {
    let w = wall();
    for camera in [cam(), distorted_cam()] {
        let pose = look_at(&Point3::new(1.8, 1.6, 1.5), &Point3::new(0.0, 1.0, 1.35), &Vector3::z()).expect("pose");
        let opts = RenderOptions { lighting: false, ..Default::default() };
        let f = render_pinhole(&w.scene, &camera, &pose, &opts);
        for fid in &w.fiducials {
            for corner in &fid.corners_world {
                let px = project_world(&camera, &pose, corner).expect("in front");
                assert!(
                    px.x > 0.0
                        && px.y > 0.0
                        && px.x < f64::from(camera.width) - 1.0
                        && px.y < f64::from(camera.height) - 1.0
                );
                // The ray through the projected (sub-pixel) location lands on the corner.
                let hit = w.scene.trace(&pixel_ray(&camera, &pose, &px), 1e3, false).expect("hit");
                assert!((hit.point - corner).norm() < 1e-6, "corner {corner} vs {}", hit.point);
                assert_eq!(hit.surface_id, fid.surface_id);
                // The rendered pixel containing it shows a point within one pixel footprint.
                let (x, y) = (px.x.round() as u32, px.y.round() as u32);
                assert_eq!(f.surface_at(x, y), Some(fid.surface_id));
                let p = w
                    .scene
                    .trace(&pixel_ray(&camera, &pose, &Point2::new(f64::from(x), f64::from(y))), 1e3, false)
                    .expect("hit");
                let footprint = f64::from(f.depth_at(x, y).expect("depth")) / camera.fx;
                assert!((p.point - corner).norm() < footprint, "pixel point {} off corner {corner}", p.point);
                // Black inside the corner, white quiet zone outside it.
                let inward = (fid.center_world - corner).normalize() * 0.015;
                let dark = project_world(&camera, &pose, &(corner + inward)).expect("in front");
                let light = project_world(&camera, &pose, &(corner - inward)).expect("in front");
                let g = |q: Point2<f64>| f.rgb_at(q.x.round() as u32, q.y.round() as u32).expect("inside")[0];
                assert!(g(dark) < 40, "inside corner grey {}", g(dark));
                assert!(g(light) > 200, "quiet zone grey {}", g(light));
            }
        }
    }
}

#[test]
fn spalling_pixel_area_matches_area_over_gsd_squared() {
    let w = wall();
    let s = &w.spalling;
    let d = 3.0;
    let camera = cam();
    let pose = fronto_parallel_pose(&s.frame.origin, &s.normal, d).expect("pose");
    let f = render_pinhole(&w.scene, &camera, &pose, &RenderOptions::default());
    let gsd = d / camera.fx;
    let expected = s.area_m2 / (gsd * gsd);
    let got = f.count_surface(s.surface_id) as f64;
    assert!(expected > 10_000.0, "region should be large in the image: {expected}");
    assert!((got - expected).abs() / expected < 0.02, "pixels {got} vs {expected}");
    // The exposed boundary lies on the wall plane and encloses the exact area.
    assert!(s.boundary_world.iter().all(|p| p.x.abs() < 1e-12));
    assert_relative_eq!(s.area_m2, sim_geometry::area::shoelace_area(&s.polygon).abs(), epsilon = 1e-15);
}
