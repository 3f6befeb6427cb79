//! Minimal SE(3) Lie-group helpers (exponential map, skew matrices).
//!
//! Tangent vectors are ordered `δ = (v, ω)` (translation first, then rotation),
//! and poses are perturbed on the left: `T ← exp(δ) · T` (Barfoot, *State
//! Estimation for Robotics*, 2017, §7.1.9 / Eq. 7.86).

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3, Vector6};

/// Skew-symmetric cross-product matrix `[w]ₓ` such that `[w]ₓ v = w × v`.
#[inline]
pub fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// SE(3) exponential map of `δ = (v, ω)` (Barfoot 2017, Eq. 7.86:
/// `exp(δ^) = [exp(ω^), J(ω) v; 0, 1]` with the left Jacobian `J`).
pub fn exp(delta: &Vector6<f64>) -> Isometry3<f64> {
    let v = Vector3::new(delta[0], delta[1], delta[2]);
    let w = Vector3::new(delta[3], delta[4], delta[5]);
    let theta2 = w.norm_squared();
    let wx = skew(&w);
    let (a, b) = if theta2 < 1e-10 {
        // Taylor expansions of (1 - cos θ)/θ² and (θ - sin θ)/θ³.
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        let theta = theta2.sqrt();
        ((1.0 - theta.cos()) / theta2, (theta - theta.sin()) / (theta2 * theta))
    };
    let jac = Matrix3::identity() + wx * a + wx * wx * b;
    Isometry3::from_parts(Translation3::from(jac * v), UnitQuaternion::from_scaled_axis(w))
}

/// Applies a left perturbation: `exp(δ) · pose`.
#[inline]
pub fn perturb_left(pose: &Isometry3<f64>, delta: &Vector6<f64>) -> Isometry3<f64> {
    exp(delta) * pose
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_small_and_large_agree_with_composition() {
        let d = Vector6::new(0.1, -0.2, 0.3, 0.4, -0.5, 0.6);
        let half = exp(&(d * 0.5));
        let full = exp(&d);
        let composed = half * half;
        assert!((full.translation.vector - composed.translation.vector).norm() < 1e-12);
        assert!(full.rotation.angle_to(&composed.rotation) < 1e-12);
        let tiny = exp(&(d * 1e-8));
        assert!((tiny.translation.vector - Vector3::new(1e-9, -2e-9, 3e-9)).norm() < 1e-15);
    }
}
