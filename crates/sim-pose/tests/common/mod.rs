//! Shared synthetic-scene helpers for the integration tests.
#![allow(dead_code)]

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

pub fn rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed)
}

pub fn random_rotation(rng: &mut StdRng) -> UnitQuaternion<f64> {
    let axis = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
    UnitQuaternion::from_scaled_axis(axis * std::f64::consts::PI * 0.9 / 3f64.sqrt())
}

pub fn random_pose(rng: &mut StdRng) -> Isometry3<f64> {
    let t = Vector3::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0));
    Isometry3::from_parts(Translation3::from(t), random_rotation(rng))
}

/// A random point in front of the camera `cam_from_world` inside a frustum of
/// half-angle ~`fov` and depth in [2, 10]; returns (world point, bearing).
pub fn point_in_view(rng: &mut StdRng, cam_from_world: &Isometry3<f64>, fov: f64) -> (Point3<f64>, Unit<Vector3<f64>>) {
    let dir = Vector3::new(rng.random_range(-fov..fov), rng.random_range(-fov..fov), 1.0);
    let depth = rng.random_range(2.0..10.0);
    let pc = Point3::from(dir.normalize() * depth);
    let pw = cam_from_world.inverse() * pc;
    (pw, Unit::new_normalize(pc.coords))
}

/// A random direction on a sphere (for spherical cameras).
pub fn random_dir(rng: &mut StdRng) -> Unit<Vector3<f64>> {
    loop {
        let v = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return Unit::new_normalize(v);
        }
    }
}

pub fn rot_err_deg(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    a.rotation.angle_to(&b.rotation).to_degrees()
}

pub fn trans_err(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

/// Smallest combined pose error among candidate solutions.
pub fn best_err(cands: &[Isometry3<f64>], gt: &Isometry3<f64>) -> f64 {
    cands.iter().map(|c| c.rotation.angle_to(&gt.rotation) + trans_err(c, gt)).fold(f64::INFINITY, f64::min)
}

use sim_pose::{Camera, Observation};

/// Gaussian-ish noise (sum of uniforms, unit variance).
pub fn gauss(rng: &mut StdRng) -> f64 {
    (0..12).map(|_| rng.random_range(0.0..1.0)).sum::<f64>() - 6.0
}

/// Perturbs a bearing by `sigma` radians-ish (tangent noise).
pub fn perturb_bearing(rng: &mut StdRng, b: &Unit<Vector3<f64>>, sigma: f64) -> Unit<Vector3<f64>> {
    let n = Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * sigma;
    Unit::new_normalize(b.into_inner() + (n - b.into_inner() * b.dot(&n)))
}

/// Pinhole pixel noise: perturb the normalised image point by `px / f`.
pub fn perturb_pinhole(rng: &mut StdRng, b: &Unit<Vector3<f64>>, px: f64, f: f64) -> Unit<Vector3<f64>> {
    let x = b.x / b.z + gauss(rng) * px / f;
    let y = b.y / b.z + gauss(rng) * px / f;
    Unit::new_normalize(Vector3::new(x, y, 1.0))
}

/// Synthetic scene for `estimate_pose`: for each camera in `visible`, `n_per_cam`
/// observations; a fraction `outlier_ratio` of all observations get a random point.
pub struct Scene {
    pub cameras: Vec<Camera>,
    pub observations: Vec<Observation>,
    pub is_inlier: Vec<bool>,
    pub gt: Isometry3<f64>,
}

pub fn make_scene(
    rng: &mut StdRng,
    cameras: Vec<Camera>,
    visible: &[usize],
    n_per_cam: usize,
    outlier_ratio: f64,
    noise: f64,
) -> Scene {
    let gt = random_pose(rng);
    let mut observations = Vec::new();
    let mut is_inlier = Vec::new();
    for &ci in visible {
        let cam = cameras[ci];
        let cam_from_world = cam.rig_from_camera.inverse() * gt;
        for _ in 0..n_per_cam {
            let (mut pw, b) = match cam.model {
                sim_pose::ErrorModel::Pinhole { fx, .. } => {
                    let (pw, b) = point_in_view(rng, &cam_from_world, 0.6);
                    (pw, if noise > 0.0 { perturb_pinhole(rng, &b, noise, fx) } else { b })
                }
                sim_pose::ErrorModel::Spherical => {
                    // Cubemap face: directions within the face frustum (|x|,|y| < z).
                    let (pw, b) = point_in_view(rng, &cam_from_world, 0.95);
                    (pw, if noise > 0.0 { perturb_bearing(rng, &b, noise) } else { b })
                }
            };
            let outlier = rng.random_range(0.0..1.0) < outlier_ratio;
            if outlier {
                // Wrong match: a random other point of the scene.
                let (p2, b2) = point_in_view(rng, &cam_from_world, 0.6);
                pw = p2
                    + Vector3::new(
                        rng.random_range(-3.0..3.0),
                        rng.random_range(-3.0..3.0),
                        rng.random_range(-3.0..3.0),
                    );
                let _ = b2;
            }
            observations.push(Observation { camera: ci, bearing: b, point: pw });
            is_inlier.push(!outlier);
        }
    }
    Scene { cameras, observations, is_inlier, gt }
}

/// Six cube-face cameras sharing the optical centre `c` (rig frame).
pub fn cubemap(c: Vector3<f64>) -> Vec<Camera> {
    use std::f64::consts::FRAC_PI_2;
    let rots = [
        UnitQuaternion::identity(),
        UnitQuaternion::from_scaled_axis(Vector3::y() * FRAC_PI_2),
        UnitQuaternion::from_scaled_axis(Vector3::y() * std::f64::consts::PI),
        UnitQuaternion::from_scaled_axis(Vector3::y() * -FRAC_PI_2),
        UnitQuaternion::from_scaled_axis(Vector3::x() * FRAC_PI_2),
        UnitQuaternion::from_scaled_axis(Vector3::x() * -FRAC_PI_2),
    ];
    rots.iter().map(|r| Camera::spherical(Isometry3::from_parts(Translation3::from(c), *r))).collect()
}

/// A non-central rig of three pinhole cameras looking in different directions.
pub fn three_camera_rig() -> Vec<Camera> {
    let mk = |t: Vector3<f64>, axis: Vector3<f64>| {
        Camera::pinhole(
            Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(axis)),
            600.0,
            600.0,
        )
    };
    vec![
        mk(Vector3::new(0.3, 0.0, 0.0), Vector3::new(0.0, 0.3, 0.0)),
        mk(Vector3::new(-0.3, 0.05, 0.0), Vector3::new(0.0, -0.4, 0.0)),
        mk(Vector3::new(0.0, 0.2, -0.3), Vector3::new(0.0, 3.0, 0.0)),
    ]
}

/// Relative translation error (normalised by max(|t|, 1)).
pub fn rel_trans_err(a: &Isometry3<f64>, gt: &Isometry3<f64>) -> f64 {
    trans_err(a, gt) / gt.translation.vector.norm().max(1.0)
}
