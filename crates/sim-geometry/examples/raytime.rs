//! Quick CPU-time ray-casting throughput probe (robust to a loaded machine):
//! measures on-CPU nanoseconds of this thread from /proc/thread-self/schedstat.
//! Usage: cargo run --release --example raytime [grid_n]

use std::time::Instant;

use nalgebra::{Point3, Vector3};
use sim_geometry::bvh::{Bvh, Ray};
use sim_geometry::mesh::grid_terrain;

fn cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse().ok()))
        .unwrap_or(0)
}

fn main() {
    let n: u32 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(708);
    let mesh = grid_terrain(n);
    let (c0, w0) = (cpu_ns(), Instant::now());
    let bvh = Bvh::build(&mesh);
    println!(
        "tris={} build cpu={:.3}s wall={:.3}s nodes={} accel={:.1}B/tri",
        mesh.len(),
        (cpu_ns() - c0) as f64 * 1e-9,
        w0.elapsed().as_secs_f64(),
        bvh.node_count(),
        bvh.acceleration_bytes() as f64 / mesh.len() as f64
    );
    let s = f64::from(n);
    let mut st = 42u64;
    let mut r = move || {
        st ^= st << 13;
        st ^= st >> 7;
        st ^= st << 17;
        (st >> 11) as f64 / (1u64 << 53) as f64
    };
    let random: Vec<Ray> = (0..100_000)
        .map(|_| {
            Ray::new(Point3::new(r() * s, r() * s, 10.0 + 20.0 * r()), Vector3::new(r() - 0.5, r() - 0.5, -0.2 - r()))
        })
        .collect();
    // Coherent: 316x316 grid of rays from a virtual camera above the terrain centre.
    let eye = Point3::new(0.5 * s, -0.1 * s, 0.3 * s + 5.0);
    let mut coherent = Vec::new();
    for j in 0..316 {
        for i in 0..316 {
            let target = Point3::new(s * f64::from(i) / 316.0, s * (0.1 + 0.9 * f64::from(j) / 316.0), 0.0);
            coherent.push(Ray::new(eye, target - eye));
        }
    }
    for (name, rays) in [("random", &random), ("coherent", &coherent)] {
        let c0 = cpu_ns();
        let mut hits = 0usize;
        let mut reps = 0;
        while cpu_ns() - c0 < 1_500_000_000 {
            hits += rays.iter().filter(|ray| bvh.intersect(ray, f64::INFINITY).is_some()).count();
            reps += 1;
        }
        let secs = (cpu_ns() - c0) as f64 * 1e-9;
        println!(
            "{name}: {:.3} Mrays/cpu-s (hit rate {:.2})",
            (reps * rays.len()) as f64 / secs * 1e-6,
            hits as f64 / (reps * rays.len()) as f64
        );
        let c0 = cpu_ns();
        let mut reps = 0;
        while cpu_ns() - c0 < 1_500_000_000 {
            std::hint::black_box(bvh.intersect_batch(rays, f64::INFINITY));
            reps += 1;
        }
        let secs = (cpu_ns() - c0) as f64 * 1e-9;
        println!("{name} intersect_batch: {:.3} Mrays/cpu-s", (reps * rays.len()) as f64 / secs * 1e-6);
    }
}
