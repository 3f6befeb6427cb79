//! Deterministic sensor noise: Gaussian image noise (grey levels), depth noise
//! (metres, LiDAR-like 1-2 cm) and pose drift. Same seed, same output.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::render::Frame;

/// Standard normal sample (Box-Muller).
pub fn gaussian<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Noise added by [`crate::render::RenderOptions::noise`] after rendering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    /// Gaussian RGB noise, standard deviation in grey levels (0 = none).
    pub rgb_sigma: f64,
    /// Gaussian depth noise, standard deviation in metres (0 = none).
    pub depth_sigma_m: f64,
    /// Seed; the same seed on the same frame gives the same noise.
    pub seed: u64,
}

impl SensorNoise {
    /// Applies both noise kinds to `frame` in place.
    pub fn apply(&self, frame: &mut Frame) {
        add_image_noise(frame, self.rgb_sigma, self.seed);
        add_depth_noise(frame, self.depth_sigma_m, self.seed ^ 0xD3E7_0000_0000_0001);
    }
}

/// Adds zero-mean Gaussian noise of `sigma` grey levels to every RGB channel
/// (rounded, clamped to `0..=255`). No-op for `sigma <= 0` or non-finite sigma.
pub fn add_image_noise(frame: &mut Frame, sigma: f64, seed: u64) {
    if !(sigma.is_finite() && sigma > 0.0) {
        return;
    }
    let mut rng = StdRng::seed_from_u64(seed);
    for c in &mut frame.rgb {
        *c = (f64::from(*c) + sigma * gaussian(&mut rng)).round().clamp(0.0, 255.0) as u8;
    }
}

/// Adds zero-mean Gaussian noise of `sigma_m` metres to every valid depth
/// (pixels with depth 0 stay 0; noisy values are kept at least 1 mm).
/// No-op for `sigma_m <= 0` or non-finite sigma.
pub fn add_depth_noise(frame: &mut Frame, sigma_m: f64, seed: u64) {
    if !(sigma_m.is_finite() && sigma_m > 0.0) {
        return;
    }
    let mut rng = StdRng::seed_from_u64(seed);
    for d in &mut frame.depth_m {
        let n = gaussian(&mut rng); // drawn for every pixel so noise is position-stable
        if *d > 0.0 {
            *d = (f64::from(*d) + sigma_m * n).max(1e-3) as f32;
        }
    }
}

/// A random rigid perturbation: rotation about a random axis by an angle with
/// per-axis standard deviation `rot_sigma_rad`, translation with per-axis
/// standard deviation `trans_sigma_m`.
pub fn random_perturbation<R: Rng + ?Sized>(rng: &mut R, trans_sigma_m: f64, rot_sigma_rad: f64) -> Isometry3<f64> {
    let t = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng)) * trans_sigma_m;
    let w = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng)) * rot_sigma_rad;
    Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_scaled_axis(w))
}

/// Odometry-like drift: returns poses `D_k * pose_k`, where the world-frame drift
/// `D_k = D_{k-1} * E_k` is a random walk of per-step perturbations `E_k`
/// ([`random_perturbation`] with the given per-step sigmas) and `D_0 = E_0`.
/// Deterministic for a given seed.
pub fn drift_poses(poses: &[Isometry3<f64>], trans_sigma_m: f64, rot_sigma_rad: f64, seed: u64) -> Vec<Isometry3<f64>> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut drift = Isometry3::identity();
    poses
        .iter()
        .map(|p| {
            drift *= random_perturbation(&mut rng, trans_sigma_m, rot_sigma_rad);
            drift * p
        })
        .collect()
}

/// Perturbs each pose independently (no accumulation) by [`random_perturbation`]:
/// `E_k * pose_k`. Deterministic for a given seed.
pub fn jitter_poses(
    poses: &[Isometry3<f64>],
    trans_sigma_m: f64,
    rot_sigma_rad: f64,
    seed: u64,
) -> Vec<Isometry3<f64>> {
    let mut rng = StdRng::seed_from_u64(seed);
    poses.iter().map(|p| random_perturbation(&mut rng, trans_sigma_m, rot_sigma_rad) * p).collect()
}
