//! Release bench of the Measure pipeline (harness-free; last line is one JSON object):
//!
//! `cargo bench -p sim-measure --bench measure`
//!
//! (a) Area error vs working distance against a mesh **reconstructed from noisy
//!     depth** (the thesis' field test, Table 3.2: 4.2% at ~1 m, 8.9% at ~5 m):
//!     the spalling wall is rendered fronto-parallel from 1, 2, 3, 5, 7.5 m; the
//!     z-depth gets Gaussian noise (σ = `SIGMA_M`), is back-projected and grid
//!     triangulated (stride `STRIDE` px) into a TriMesh, and the boundary —
//!     both the exact projection of the true outline and the pixel contour of
//!     the rendered mask — is measured against that mesh. `TRIALS` noise seeds.
//! (b) Ray-cast time of a boundary on a 1M-triangle mesh (`grid_terrain(708)`),
//!     BVH vs the brute-force Algorithm 1 loop, from the same run.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use sim_geometry::bvh::{Bvh, brute_force_intersect};
use sim_geometry::camera::PinholeCamera;
use sim_geometry::mesh::{TriMesh, grid_terrain};
use sim_measure::raycast::{MAX_RANGE_M, cast_pixels};
use sim_measure::{PosedCamera, measure_area};
use sim_scene::library::{fronto_parallel_pose, spalling_wall};
use sim_scene::noise::add_depth_noise;
use sim_scene::render::{Frame, RenderOptions, look_at, project_world, render_pinhole};

const DISTANCES: [f64; 5] = [1.0, 2.0, 3.0, 5.0, 7.5];
const SIGMA_M: f64 = 0.015;
const STRIDE: u32 = 3;
const TRIALS: u64 = 5;

/// Grid triangulation of back-projected depth pixels (every `stride` px), in the
/// world frame. Quads with a missing depth or a >10% depth jump are skipped.
fn depth_mesh(frame: &Frame, cam: &PinholeCamera, pose: &Isometry3<f64>, stride: u32) -> TriMesh {
    let (gw, gh) = (frame.width.div_ceil(stride), frame.height.div_ceil(stride));
    let mut index = vec![u32::MAX; (gw * gh) as usize];
    let mut depth = vec![0.0f64; (gw * gh) as usize];
    let mut vertices = Vec::new();
    for j in 0..gh {
        for i in 0..gw {
            let (x, y) = (i * stride, j * stride);
            let z = f64::from(frame.depth_at(x, y).unwrap_or(0.0));
            if z > 0.0 {
                let n = cam.pixel_to_normalized(&Point2::new(f64::from(x), f64::from(y)));
                let p = pose * Point3::new(n.x * z, n.y * z, z);
                index[(j * gw + i) as usize] = vertices.len() as u32;
                depth[(j * gw + i) as usize] = z;
                vertices.push(p);
            }
        }
    }
    let mut triangles = Vec::new();
    for j in 0..gh - 1 {
        for i in 0..gw - 1 {
            let k = [j * gw + i, j * gw + i + 1, (j + 1) * gw + i, (j + 1) * gw + i + 1].map(|k| k as usize);
            if k.iter().any(|&k| index[k] == u32::MAX) {
                continue;
            }
            let (lo, hi) = k.iter().fold((f64::MAX, 0.0f64), |(lo, hi), &k| (lo.min(depth[k]), hi.max(depth[k])));
            if hi > 1.1 * lo {
                continue;
            }
            let [a, b, c, d] = k.map(|k| index[k]);
            triangles.push([a, c, b]);
            triangles.push([b, c, d]);
        }
    }
    TriMesh { vertices, triangles }
}

struct Row {
    distance: f64,
    gsd_mm: f64,
    truth_err: f64,
    truth_bias: f64,
    contour_err: f64,
    contour_bias: f64,
    sigma_pct: f64,
    rms_mm: f64,
    misses: usize,
    triangles: usize,
}

fn area_vs_distance() -> Vec<Row> {
    let w = spalling_wall(11, false).expect("scene");
    let truth = w.spalling.area_m2;
    let cam = PinholeCamera::from_hfov(1920, 1440, 80.0);
    let mut rows = Vec::new();
    for &d in &DISTANCES {
        let pose = fronto_parallel_pose(&w.spalling.frame.origin, &w.spalling.normal, d).expect("pose");
        let exact =
            render_pinhole(&w.scene, &cam, &pose, &RenderOptions { lighting: false, ..RenderOptions::default() });
        let mask = exact.mask_of(w.spalling.surface_id);
        let contour = common::pixel_contour(&mask, cam.width as usize, cam.height as usize);
        let true_px: Vec<Point2<f64>> =
            w.spalling.boundary_world.iter().filter_map(|p| project_world(&cam, &pose, p)).collect();
        let pc = PosedCamera::new(cam, pose);
        let (mut te, mut tb, mut ce, mut cb, mut sig, mut rms, mut misses, mut tris, mut gsd) =
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0);
        for seed in 0..TRIALS {
            let mut noisy = exact.clone();
            add_depth_noise(&mut noisy, SIGMA_M, 1000 + seed);
            let mesh = depth_mesh(&noisy, &cam, &pose, STRIDE);
            tris = mesh.len();
            let bvh = Bvh::build_owned(mesh);
            let t = measure_area(&bvh, &pc, &true_px, &[]).expect("truth boundary");
            let c = measure_area(&bvh, &pc, &contour, &[]).expect("contour boundary");
            let (et, ec) = ((t.area_m2 - truth) / truth, (c.area_m2 - truth) / truth);
            te += et.abs();
            tb += et;
            ce += ec.abs();
            cb += ec;
            sig += c.area_uncertainty_m2 / truth;
            rms += c.plane_rms_residual_m;
            misses += t.rays_missed + c.rays_missed;
            gsd = c.gsd_m_per_px;
        }
        let n = TRIALS as f64;
        rows.push(Row {
            distance: d,
            gsd_mm: gsd * 1e3,
            truth_err: 100.0 * te / n,
            truth_bias: 100.0 * tb / n,
            contour_err: 100.0 * ce / n,
            contour_bias: 100.0 * cb / n,
            sigma_pct: 100.0 * sig / n,
            rms_mm: 1e3 * rms / n,
            misses,
            triangles: tris,
        });
    }
    rows
}

struct Speed {
    triangles: usize,
    build_s: f64,
    rays: usize,
    bvh_us_per_ray: f64,
    brute_rays: usize,
    brute_us_per_ray: f64,
    measure_ms: f64,
}

fn raycast_speed() -> Speed {
    let mesh = grid_terrain(708);
    let triangles = mesh.len();
    let t0 = Instant::now();
    let bvh = Bvh::build(&mesh);
    let build_s = t0.elapsed().as_secs_f64();
    let cam = PinholeCamera::from_hfov(1920, 1440, 70.0);
    let pose = look_at(&Point3::new(354.0, 354.0, 40.0), &Point3::new(360.0, 350.0, 0.0), &Vector3::y()).expect("pose");
    let pc = PosedCamera::new(cam, pose);
    // A 256-point boundary (an ellipse of a region ~12 m across on the terrain).
    let boundary: Vec<Point2<f64>> = (0..256)
        .map(|i| {
            let a = std::f64::consts::TAU * f64::from(i) / 256.0;
            Point2::new(960.0 + 300.0 * a.cos(), 720.0 + 200.0 * a.sin())
        })
        .collect();
    let reps = 200;
    let t0 = Instant::now();
    let mut hits = 0;
    for _ in 0..reps {
        hits += cast_pixels(&bvh, &pc, &boundary).iter().flatten().count();
    }
    let bvh_us_per_ray = t0.elapsed().as_secs_f64() * 1e6 / (reps * boundary.len()) as f64;
    assert_eq!(hits, reps * boundary.len(), "every boundary ray hits the terrain");
    let brute_rays = 8;
    let t0 = Instant::now();
    for px in boundary.iter().step_by(boundary.len() / brute_rays) {
        let ray = cam.ray_through_pixel(&pc.surface_from_camera, px);
        let b = brute_force_intersect(&mesh, &ray, MAX_RANGE_M).expect("brute hit");
        let h = bvh.intersect(&ray, MAX_RANGE_M).expect("bvh hit");
        assert_eq!((b.triangle, b.t.to_bits()), (h.triangle, h.t.to_bits()), "BVH and Algorithm 1 agree");
    }
    let brute_us_per_ray = t0.elapsed().as_secs_f64() * 1e6 / brute_rays as f64;
    let t0 = Instant::now();
    let m = measure_area(&bvh, &pc, &boundary, &[]).expect("measures");
    let measure_ms = t0.elapsed().as_secs_f64() * 1e3;
    assert_eq!(m.rays_missed, 0);
    Speed { triangles, build_s, rays: boundary.len(), bvh_us_per_ray, brute_rays, brute_us_per_ray, measure_ms }
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // `cargo bench -- --list` / `cargo test --benches`
    }
    println!(
        "(a) area error vs working distance: depth noise σ = {} cm, mesh stride {STRIDE} px, {TRIALS} trials",
        SIGMA_M * 100.0
    );
    println!("    thesis Table 3.2 (HoloLens 2 field test): 4.2% at ~1 m, 8.9% at ~5 m");
    println!(
        "    dist_m  gsd_mm  |err|_truth%  bias_truth%  |err|_contour%  bias_contour%  pred_sigma%  plane_rms_mm  misses  mesh_tris"
    );
    let rows = area_vs_distance();
    for r in &rows {
        println!(
            "    {:>6.1}  {:>6.2}  {:>12.3}  {:>11.3}  {:>14.3}  {:>13.3}  {:>11.3}  {:>12.2}  {:>6}  {:>9}",
            r.distance,
            r.gsd_mm,
            r.truth_err,
            r.truth_bias,
            r.contour_err,
            r.contour_bias,
            r.sigma_pct,
            r.rms_mm,
            r.misses,
            r.triangles
        );
    }
    let s = raycast_speed();
    let ratio = s.brute_us_per_ray / s.bvh_us_per_ray;
    println!(
        "(b) {} triangles: BVH build {:.3} s; boundary of {} rays: BVH {:.3} µs/ray, brute-force Algorithm 1 {:.0} µs/ray ({} rays) -> {:.0}x; measure_area {:.3} ms",
        s.triangles, s.build_s, s.rays, s.bvh_us_per_ray, s.brute_us_per_ray, s.brute_rays, ratio, s.measure_ms
    );
    let dist: Vec<String> = rows
        .iter()
        .map(|r| {
            format!(
                "{{\"distance_m\":{},\"gsd_mm\":{:.3},\"area_err_truth_pct\":{:.3},\"area_err_contour_pct\":{:.3},\"bias_contour_pct\":{:.3},\"pred_sigma_pct\":{:.3}}}",
                r.distance, r.gsd_mm, r.truth_err, r.contour_err, r.contour_bias, r.sigma_pct
            )
        })
        .collect();
    println!(
        "{{\"depth_sigma_m\":{SIGMA_M},\"stride_px\":{STRIDE},\"trials\":{TRIALS},\"area_vs_distance\":[{}],\"raycast\":{{\"triangles\":{},\"bvh_build_s\":{:.4},\"boundary_rays\":{},\"bvh_us_per_ray\":{:.4},\"brute_us_per_ray\":{:.1},\"speedup\":{:.1},\"measure_ms\":{:.4}}}}}",
        dist.join(","),
        s.triangles,
        s.build_s,
        s.rays,
        s.bvh_us_per_ray,
        s.brute_us_per_ray,
        ratio,
        s.measure_ms
    );
}
