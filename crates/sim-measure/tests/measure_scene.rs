//! `measure` against rendered ground truth (sim-scene): known spalling areas,
//! fronto-parallel and oblique, with lens distortion, from exact boundary
//! projections and from rendered-mask contours; misses; cracks.

mod common;

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use sim_geometry::area::shoelace_area;
use sim_geometry::bvh::Bvh;
use sim_geometry::camera::{Distortion, PinholeCamera};
use sim_measure::{Mask, MeasureError, PosedCamera, decode_mask, measure_area, measure_crack};
use sim_scene::library::{WallScene, fronto_parallel_pose, spalling_wall};
use sim_scene::render::{look_at, project_world};

fn camera(distorted: bool) -> PinholeCamera {
    let mut c = PinholeCamera::from_hfov(1280, 960, 60.0);
    if distorted {
        c.distortion = Distortion { k1: -0.12, k2: 0.03, p1: 0.0005, p2: -0.0003, k3: 0.0 };
    }
    c
}

fn wall() -> (WallScene, Bvh) {
    let w = spalling_wall(11, false).expect("scene");
    let bvh = Bvh::build(w.scene.mesh());
    (w, bvh)
}

fn oblique_pose(w: &WallScene, distance: f64, yaw_deg: f64) -> Isometry3<f64> {
    let c = w.spalling.frame.origin;
    let a = yaw_deg.to_radians();
    let eye = c + Vector3::new(a.cos(), a.sin(), 0.15) * distance;
    look_at(&eye, &c, &Vector3::z()).expect("pose")
}

fn true_pixels(w: &WallScene, cam: &PinholeCamera, pose: &Isometry3<f64>) -> Vec<Point2<f64>> {
    w.spalling.boundary_world.iter().map(|p| project_world(cam, pose, p).expect("in front")).collect()
}

#[test]
fn true_boundary_fronto_parallel_and_oblique_within_1_percent() {
    let (w, bvh) = wall();
    for (name, pose, distorted) in [
        ("fronto 2 m", fronto_parallel_pose(&w.spalling.frame.origin, &w.spalling.normal, 2.0).expect("pose"), false),
        (
            "fronto 2 m distorted",
            fronto_parallel_pose(&w.spalling.frame.origin, &w.spalling.normal, 2.0).expect("pose"),
            true,
        ),
        ("oblique 50° 3 m distorted", oblique_pose(&w, 3.0, 50.0), true),
    ] {
        let cam = camera(distorted);
        let px = true_pixels(&w, &cam, &pose);
        let m = measure_area(&bvh, &PosedCamera::new(cam, pose), &px, &[]).expect("measures");
        let err = (m.area_m2 - w.spalling.area_m2).abs() / w.spalling.area_m2;
        assert!(err < 0.01, "{name}: {} vs {} ({:.4}%)", m.area_m2, w.spalling.area_m2, 100.0 * err);
        assert_eq!(m.rays_missed, 0);
        assert!(m.surface_area_m2.is_none(), "{name}: the wall is planar");
        assert!(m.plane_rms_residual_m < 1e-6);
        assert!(m.plane.normal.x > 0.99, "{name}: normal {:?} faces the camera side (+x)", m.plane.normal);
        assert!(m.area_uncertainty_m2 > 0.0 && m.area_uncertainty_m2 < 0.05 * m.area_m2);
    }
}

#[test]
fn rendered_mask_contour_within_a_few_percent() {
    let (w, bvh) = wall();
    for (name, pose) in [
        ("fronto 2 m", fronto_parallel_pose(&w.spalling.frame.origin, &w.spalling.normal, 2.0).expect("pose")),
        ("oblique 45° 2.5 m", oblique_pose(&w, 2.5, -45.0)),
    ] {
        let cam = camera(true);
        let mask = common::render_mask(&w.scene, &cam, &pose, w.spalling.surface_id);
        let ring = common::pixel_contour(&mask, cam.width as usize, cam.height as usize);
        let count = mask.iter().filter(|&&v| v > 0).count() as f64;
        assert!((shoelace_area(&ring).abs() - count).abs() < 1e-6, "corner contour encloses the pixels");
        let m = measure_area(&bvh, &PosedCamera::new(cam, pose), &ring, &[]).expect("measures");
        let err = (m.area_m2 - w.spalling.area_m2).abs() / w.spalling.area_m2;
        eprintln!(
            "contour {name}: {} vs {} m² ({:.3}%), sigma {:.5}",
            m.area_m2,
            w.spalling.area_m2,
            100.0 * err,
            m.area_uncertainty_m2
        );
        assert!(err < 0.03, "{name}: {} vs {} ({:.3}%)", m.area_m2, w.spalling.area_m2, 100.0 * err);
        assert!(m.area_m2 - w.spalling.area_m2 < 3.0 * m.area_uncertainty_m2 + 1e-9, "{name}: within 3 sigma");
    }
}

#[test]
fn misses_are_counted_and_all_miss_fails() {
    let (w, bvh) = wall();
    let pose = fronto_parallel_pose(&w.spalling.frame.origin, &w.spalling.normal, 2.0).expect("pose");
    let cam = camera(false);
    let mut px = true_pixels(&w, &cam, &pose);
    let n = px.len();
    px.insert(3, Point2::new(640.0, -8000.0)); // steeply upwards: over the 3 m wall, into the sky
    let m = measure_area(&bvh, &PosedCamera::new(cam, pose), &px, &[]).expect("measures");
    assert_eq!((m.rays_total, m.rays_missed), (n + 1, 1));
    assert!((m.area_m2 - w.spalling.area_m2).abs() / w.spalling.area_m2 < 0.01);

    let sky = look_at(&Point3::new(3.0, -1.0, 1.5), &Point3::new(3.0, -1.0, 50.0), &Vector3::x()).expect("pose");
    let r = measure_area(&bvh, &PosedCamera::new(cam, sky), &true_pixels(&w, &cam, &pose), &[]);
    assert_eq!(r, Err(MeasureError::SurfaceNotCovered { hits: 0, total: n }));
}

fn crack_case(length: f64, width: f64, angle_deg: f64, distance: f64) -> (f64, f64) {
    let s = common::crack_scene(length, width, angle_deg.to_radians());
    let cam = PinholeCamera::from_hfov(1600, 1200, 70.0);
    let pose = fronto_parallel_pose(&s.center, &Vector3::x(), distance).expect("pose");
    let mask = common::render_mask(&s.scene, &cam, &pose, s.crack_id);
    let png = common::png_gray(&mask, cam.width, cam.height);
    let m: Mask = decode_mask(&png, cam.width, cam.height, 10_000_000).expect("decodes");
    let bvh = Bvh::build(s.scene.mesh());
    let c = measure_crack(&bvh, &PosedCamera::new(cam, pose), &m).expect("measures");
    assert_eq!(c.rays_missed, 0);
    (c.length_m, c.mean_width_mm)
}

#[test]
fn crack_length_and_width() {
    // f = 800/tan(35°) ≈ 1143 px: at 1 m the GSD is 0.875 mm, so 5 mm ≈ 5.7 px.
    for (angle, distance) in [(0.0, 1.0), (23.0, 1.0), (60.0, 1.2)] {
        let (len, width_mm) = crack_case(0.6, 0.005, angle, distance);
        eprintln!("crack {angle}° at {distance} m: length {len:.4} m (true 0.6), mean width {width_mm:.2} mm (true 5)");
        assert!((len - 0.6).abs() / 0.6 < 0.03, "angle {angle}: length {len}");
        assert!((width_mm - 5.0).abs() / 5.0 < 0.1, "angle {angle}: mean width {width_mm} mm");
    }
}

#[test]
fn mask_errors_are_typed() {
    let png = common::png_gray(&[0; 16], 4, 4);
    assert!(matches!(decode_mask(&png, 5, 4, 100), Err(MeasureError::Mask(_))));
    assert!(matches!(decode_mask(&png, 4, 4, 15), Err(MeasureError::MaskTooLarge { pixels: 16, max: 15 })));
    assert!(matches!(decode_mask(b"not a png", 4, 4, 100), Err(MeasureError::Mask(_))));
    let cam = PosedCamera::new(PinholeCamera::new(10.0, 10.0, 2.0, 2.0, 4, 4), Isometry3::identity());
    let bvh = Bvh::build(&sim_geometry::mesh::box_mesh(Point3::new(-1.0, -1.0, 1.0), Point3::new(1.0, 1.0, 2.0)));
    let empty = decode_mask(&png, 4, 4, 100).expect("decodes");
    assert!(matches!(measure_crack(&bvh, &cam, &empty), Err(MeasureError::Mask(_))));
}
