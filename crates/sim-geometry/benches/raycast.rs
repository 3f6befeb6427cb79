//! BVH ray casting vs brute force (thesis Algorithm 1) on synthetic terrain of
//! ~10k, ~100k and ~1M triangles; BVH build time; memory per triangle.
//!
//! Times are **thread CPU time** by default (robust on the shared 2-core box);
//! set `SIM_BENCH_WALL=1` for criterion's wall-clock measurement.

#[path = "support/cpu_time.rs"]
mod cpu_time;

use std::hint::black_box;
use std::time::Instant;

use criterion::measurement::Measurement;
use criterion::{BenchmarkId, Criterion, Throughput};
use nalgebra::{Point2, Point3, UnitQuaternion, Vector3};
use sim_geometry::bvh::{Bvh, Ray, brute_force_intersect};
use sim_geometry::camera::PinholeCamera;
use sim_geometry::frames::Transform;
use sim_geometry::mesh::{TriMesh, grid_terrain};
use sim_geometry::{CamQuery, MapQuery};

const SIZES: [(u32, &str); 3] = [(71, "10k"), (224, "100k"), (708, "1M")];

fn xorshift(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed | 1;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// 640x480 primary rays (scanline order) of an oblique camera looking at the terrain centre.
fn camera_rays(n: u32) -> Vec<Ray> {
    let s = f64::from(n);
    let cam = PinholeCamera::from_hfov(640, 480, 70.0);
    let eye = Point3::new(0.5 * s, -0.1 * s, 0.3 * s + 5.0);
    let target = Point3::new(0.5 * s, 0.5 * s, 0.0);
    // Camera looks along +z; build a camera-to-map rotation via look_at.
    let rot = UnitQuaternion::face_towards(&(target - eye), &Vector3::new(0.0, 0.0, -1.0));
    let pose: Transform<MapQuery, CamQuery> = Transform::from_parts(rot, eye.coords);
    let mut rays = Vec::with_capacity(640 * 480);
    for j in 0..480 {
        for i in 0..640 {
            rays.push(cam.ray_through_pixel(&pose, &Point2::new(f64::from(i), f64::from(j))));
        }
    }
    rays
}

/// Incoherent rays: random origins above the terrain, random downward directions.
fn random_rays(n: u32, count: usize) -> Vec<Ray> {
    let s = f64::from(n);
    let mut r = xorshift(42);
    (0..count)
        .map(|_| {
            let o = Point3::new(r() * s, r() * s, 10.0 + 20.0 * r());
            Ray::new(o, Vector3::new(r() - 0.5, r() - 0.5, -0.2 - r()))
        })
        .collect()
}

fn report(label: &str, mesh: &TriMesh, bvh: &Bvh, build_s: f64, build_cpu_s: f64) {
    let tris = mesh.len() as f64;
    println!(
        "[{label}] triangles={} nodes={} build={:.3}s wall / {:.3}s cpu accel={:.1} B/tri total(incl. mesh copy)={:.1} B/tri",
        mesh.len(),
        bvh.node_count(),
        build_s,
        build_cpu_s,
        bvh.acceleration_bytes() as f64 / tris,
        bvh.memory_bytes() as f64 / tris
    );
    let hits = camera_rays_hits(bvh, mesh);
    println!("[{label}] camera rays hitting: {hits}/{}", 640 * 480);
}

fn camera_rays_hits(bvh: &Bvh, mesh: &TriMesh) -> usize {
    let n = (mesh.vertices.len() as f64).sqrt() as u32 - 1;
    camera_rays(n).iter().filter(|r| bvh.intersect(r, f64::INFINITY).is_some()).count()
}

fn bench_raycast<M: Measurement>(c: &mut Criterion<M>) {
    for (n, label) in SIZES {
        let mesh = grid_terrain(n);
        let (t0, c0) = (Instant::now(), cpu_time::thread_cpu_ns().unwrap_or(0));
        let bvh = Bvh::build(&mesh);
        let cpu = cpu_time::thread_cpu_ns().unwrap_or(0).saturating_sub(c0) as f64 * 1e-9;
        report(label, &mesh, &bvh, t0.elapsed().as_secs_f64(), cpu);

        let mut g = c.benchmark_group(format!("raycast_{label}"));
        g.sample_size(10);
        let cam = camera_rays(n);
        g.throughput(Throughput::Elements(cam.len() as u64));
        g.bench_function(BenchmarkId::new("bvh_camera_rays", label), |b| {
            b.iter(|| cam.iter().filter(|r| bvh.intersect(black_box(r), f64::INFINITY).is_some()).count())
        });
        let rnd = random_rays(n, 10_000);
        g.throughput(Throughput::Elements(rnd.len() as u64));
        g.bench_function(BenchmarkId::new("bvh_random_rays", label), |b| {
            b.iter(|| rnd.iter().filter(|r| bvh.intersect(black_box(r), f64::INFINITY).is_some()).count())
        });
        g.bench_function(BenchmarkId::new("bvh_batch_random_rays", label), |b| {
            b.iter(|| bvh.intersect_batch(black_box(&rnd), f64::INFINITY))
        });
        g.bench_function(BenchmarkId::new("bvh_any_random_rays", label), |b| {
            b.iter(|| rnd.iter().filter(|r| bvh.intersect_any(black_box(r), f64::INFINITY)).count())
        });
        let few = match label {
            "10k" => 64,
            "100k" => 8,
            _ => 2,
        };
        g.throughput(Throughput::Elements(few as u64));
        g.bench_function(BenchmarkId::new("brute_force_algorithm1", label), |b| {
            b.iter(|| {
                rnd[..few]
                    .iter()
                    .filter(|r| brute_force_intersect(&mesh, black_box(r), f64::INFINITY).is_some())
                    .count()
            })
        });
        g.finish();
    }
}

fn bench_build<M: Measurement>(c: &mut Criterion<M>) {
    let mut g = c.benchmark_group("bvh_build");
    g.sample_size(10);
    for (n, label) in SIZES {
        let mesh = grid_terrain(n);
        g.throughput(Throughput::Elements(mesh.len() as u64));
        g.bench_function(BenchmarkId::new("binned_sah", label), |b| b.iter(|| Bvh::build(black_box(&mesh))));
    }
    g.finish();
}

fn run<M: Measurement>(mut c: Criterion<M>) {
    bench_raycast(&mut c);
    bench_build(&mut c);
    c.final_summary();
}

fn main() {
    if std::env::var_os(sim_env::BENCH_WALL).is_some() || cpu_time::thread_cpu_ns().is_none() {
        println!("measurement: wall clock");
        run(Criterion::default().configure_from_args());
    } else {
        println!("measurement: thread CPU time (set SIM_BENCH_WALL=1 for wall clock)");
        run(Criterion::default().with_measurement(cpu_time::ThreadCpuTime).configure_from_args());
    }
}
