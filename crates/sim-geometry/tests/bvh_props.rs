//! BVH vs brute force (thesis Algorithm 1) on random and structured meshes.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nalgebra::{Point3, Vector3};
use proptest::prelude::*;
use sim_geometry::bvh::{Bvh, Ray, algorithm1_ray_cast, brute_force_intersect};
use sim_geometry::mesh::{TriMesh, box_mesh, grid_terrain};

/// Deterministic xorshift for mesh generation inside proptest cases.
fn rng(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn random_soup(seed: u64, n: usize) -> TriMesh {
    let mut r = rng(seed);
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for i in 0..n {
        let c = Point3::new(r() * 10.0 - 5.0, r() * 10.0 - 5.0, r() * 10.0 - 5.0);
        for _ in 0..3 {
            vertices.push(c + Vector3::new(r() - 0.5, r() - 0.5, r() - 0.5) * 2.0);
        }
        let b = 3 * i as u32;
        triangles.push([b, b + 1, b + 2]);
    }
    TriMesh { vertices, triangles }
}

fn check_same(mesh: &TriMesh, bvh: &Bvh, ray: &Ray, t_max: f64) {
    let a = bvh.intersect(ray, t_max);
    let b = brute_force_intersect(mesh, ray, t_max);
    match (a, b) {
        (None, None) => {}
        (Some(a), Some(b)) => {
            assert!((a.t - b.t).abs() <= 1e-9 * (1.0 + b.t), "t {} vs {}", a.t, b.t);
            if a.triangle != b.triangle {
                // Only acceptable as an exact tie: the BVH's triangle must be hit at the same t.
                let only =
                    TriMesh { vertices: mesh.vertices.clone(), triangles: vec![mesh.triangles[a.triangle as usize]] };
                let h = brute_force_intersect(&only, ray, f64::INFINITY).expect("tie triangle hit");
                assert!((h.t - b.t).abs() <= 1e-9 * (1.0 + b.t));
            }
        }
        (a, b) => panic!("bvh {a:?} vs brute {b:?} for {ray:?}"),
    }
    assert_eq!(bvh.intersect_any(ray, t_max), b.is_some());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn bvh_matches_brute_force_on_random_soup(seed in any::<u64>(), n in 1usize..400, rays in 1u64..40) {
        let mesh = random_soup(seed, n);
        let bvh = Bvh::build(&mesh);
        let mut r = rng(seed ^ 0xABCD);
        for _ in 0..rays {
            let o = Point3::new(r() * 16.0 - 8.0, r() * 16.0 - 8.0, r() * 16.0 - 8.0);
            let d = Vector3::new(r() - 0.5, r() - 0.5, r() - 0.5) * (0.1 + 3.0 * r());
            let t_max = if r() < 0.3 { 2.0 } else { f64::INFINITY };
            check_same(&mesh, &bvh, &Ray::new(o, d), t_max);
        }
    }
}

#[test]
fn bvh_matches_brute_force_on_terrain_with_axis_aligned_rays() {
    let mesh = grid_terrain(30);
    let bvh = Bvh::build(&mesh);
    let mut r = rng(7);
    for _ in 0..500 {
        let o = Point3::new(r() * 30.0, r() * 30.0, 10.0);
        check_same(&mesh, &bvh, &Ray::new(o, -Vector3::z()), f64::INFINITY);
        let o2 = Point3::new(-1.0, r() * 30.0, r() * 4.0 - 2.0);
        check_same(&mesh, &bvh, &Ray::new(o2, Vector3::new(1.0, 0.0, 0.0)), f64::INFINITY);
        let d = Vector3::new(r() - 0.5, r() - 0.5, -r());
        check_same(&mesh, &bvh, &Ray::new(o, d), f64::INFINITY);
    }
}

#[test]
fn algorithm1_literal_agrees() {
    let mesh = grid_terrain(12);
    let bvh = Bvh::build(&mesh);
    let mut r = rng(3);
    for _ in 0..200 {
        let ray = Ray::new(Point3::new(r() * 12.0, r() * 12.0, 8.0), Vector3::new(r() - 0.5, r() - 0.5, -1.0));
        let a = bvh.intersect(&ray, f64::INFINITY).map(|h| h.t);
        let b = algorithm1_ray_cast(&mesh, &ray).map(|h| h.0);
        match (a, b) {
            (Some(a), Some(b)) => assert!((a - b).abs() < 1e-9),
            (a, b) => assert_eq!(a.is_some(), b.is_some(), "{a:?} {b:?}"),
        }
    }
}

#[test]
fn inside_box_every_ray_hits_watertight() {
    let mesh = box_mesh(Point3::new(-1.0, -2.0, -3.0), Point3::new(1.0, 2.0, 3.0));
    let bvh = Bvh::build(&mesh);
    let mut r = rng(11);
    for _ in 0..2000 {
        let d = Vector3::new(r() - 0.5, r() - 0.5, r() - 0.5);
        let ray = Ray::new(Point3::new(0.1, 0.2, 0.3), d);
        let h = bvh.intersect(&ray, f64::INFINITY).expect("closed box must be hit");
        let p = h.point(&ray);
        let on_face =
            (p.x.abs() - 1.0).abs() < 1e-9 || (p.y.abs() - 2.0).abs() < 1e-9 || (p.z.abs() - 3.0).abs() < 1e-9;
        assert!(on_face, "{p:?}");
    }
    // Diagonal rays through edges/corners.
    for d in [Vector3::new(1.0, 2.0, 0.0), Vector3::new(1.0, 2.0, 3.0), Vector3::new(-1.0, 0.0, 3.0)] {
        assert!(bvh.intersect(&Ray::new(Point3::origin(), d), f64::INFINITY).is_some());
    }
}

#[test]
fn hit_fields_and_batch() {
    let mesh = TriMesh::new(
        vec![Point3::new(0.0, 0.0, 5.0), Point3::new(1.0, 0.0, 5.0), Point3::new(0.0, 1.0, 5.0)],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let bvh = Bvh::build(&mesh);
    let ray = Ray::new(Point3::new(0.25, 0.5, 0.0), Vector3::new(0.0, 0.0, 2.0));
    let h = bvh.intersect(&ray, f64::INFINITY).unwrap();
    assert!((h.t - 2.5).abs() < 1e-12 && (h.u - 0.25).abs() < 1e-12 && (h.v - 0.5).abs() < 1e-12);
    assert!((h.point(&ray) - Point3::new(0.25, 0.5, 5.0)).norm() < 1e-12);
    assert!(bvh.intersect(&ray, 2.5).is_none(), "t_max is exclusive");
    assert!(bvh.intersect(&Ray::new(ray.origin, -ray.dir), f64::INFINITY).is_none(), "behind origin");
    let rays = vec![ray; 3000];
    let seq = bvh.intersect_batch(&rays, f64::INFINITY);
    assert_eq!(seq, bvh.intersect_batch_par(&rays, f64::INFINITY, 2));
    assert!(bvh.memory_bytes() > 0 && bvh.mesh().len() == 1);
}

#[test]
fn invalid_and_empty_meshes_do_not_panic() {
    let bad = TriMesh {
        vertices: vec![Point3::origin(), Point3::new(f64::NAN, 0.0, 0.0)],
        triangles: vec![[0, 1, 5], [0, 1, 1]],
    };
    let bvh = Bvh::build(&bad);
    let ray = Ray::new(Point3::new(0.0, 0.0, -1.0), Vector3::z());
    assert!(bvh.intersect(&ray, f64::INFINITY).is_none());
    let empty = Bvh::build(&TriMesh::default());
    assert!(empty.intersect(&ray, f64::INFINITY).is_none());
    assert!(!empty.intersect_any(&ray, f64::INFINITY));
    // Degenerate: many identical triangles (all centroids equal).
    let v = vec![Point3::new(-1.0, -1.0, 1.0), Point3::new(1.0, -1.0, 1.0), Point3::new(0.0, 1.0, 1.0)];
    let same = TriMesh { vertices: v, triangles: vec![[0, 1, 2]; 100] };
    let b = Bvh::build(&same);
    assert_eq!(b.intersect(&ray, f64::INFINITY).map(|h| h.t), Some(2.0));
}

#[test]
fn axis_parallel_rays_lying_in_box_planes_still_hit() {
    // Origins on grid lines x = i make (box.min.x - origin.x) * (1/0) = 0 * inf.
    let mesh = grid_terrain(16);
    let bvh = Bvh::build(&mesh);
    for i in 0..=16 {
        for j in [0.25, 3.5, 7.75, 15.5] {
            let ray = Ray::new(Point3::new(f64::from(i), j, 20.0), Vector3::new(0.0, 0.0, -1.0));
            check_same(&mesh, &bvh, &ray, f64::INFINITY);
            assert!(bvh.intersect(&ray, f64::INFINITY).is_some(), "x = {i}, y = {j}");
            let ray2 = Ray::new(Point3::new(-5.0, f64::from(i), 0.0), Vector3::new(1.0, 0.0, 0.0));
            check_same(&mesh, &bvh, &ray2, f64::INFINITY);
        }
    }
}

#[test]
fn large_batch_matches_single_ray_results() {
    let mesh = grid_terrain(40);
    let bvh = Bvh::build(&mesh);
    let mut r = rng(5);
    let rays: Vec<Ray> = (0..5000)
        .map(|_| {
            Ray::new(Point3::new(r() * 40.0, r() * 40.0, 5.0 + r() * 5.0), Vector3::new(r() - 0.5, r() - 0.5, -r()))
        })
        .collect();
    let single: Vec<_> = rays.iter().map(|ray| bvh.intersect(ray, f64::INFINITY)).collect();
    assert_eq!(bvh.intersect_batch(&rays, f64::INFINITY), single);
    assert_eq!(bvh.intersect_batch_par(&rays, f64::INFINITY, 2), single);
}
