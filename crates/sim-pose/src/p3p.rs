//! Lambda Twist P3P (M. Persson and K. Nordberg, "Lambda Twist: An Accurate
//! Fast Robust Perspective Three Point (P3P) Solver", ECCV 2018, Algorithm 1).
//!
//! The three depth equations `|λᵢyᵢ − λⱼyⱼ|² = |xᵢ − xⱼ|²` (paper Eq. 3) are
//! combined into a homogeneous pencil `D₀ = D₁ + γD₂` (Eq. 9–11); a single root
//! of the cubic `det(D₀) = 0` (Eq. 12) makes `D₀` a degenerate conic whose
//! eigen-decomposition (Eq. 14–18) factors it into two lines, each giving a
//! quadratic in `τ = λ₃/λ₂` (Eq. 19–21). The depths are polished with the
//! Gauss-Newton refinement of §3.8 and the pose follows from Eq. 22–24.
//!
//! This is the P3P step of the SSL/MSL localisation pipeline (thesis Ch. 4,
//! "P3P RANSAC", and Ch. 5 MSL, minimal solutions of Eq. 5.3).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};

/// Solves P3P for a calibrated central camera.
///
/// `bearings[i]` is the unit direction (camera frame) of world point `points[i]`.
/// Returns up to four camera-from-world poses `T_c_w` with `bearingᵢ ∝ T_c_w · Xᵢ`
/// and positive depths. Degenerate input (collinear / coincident points) yields
/// an empty vector, never a panic.
pub fn p3p(bearings: [Unit<Vector3<f64>>; 3], points: [Point3<f64>; 3]) -> Vec<Isometry3<f64>> {
    let mut out = Vec::with_capacity(4);
    p3p_into(&bearings, &points, &mut out);
    out
}

/// Allocation-free variant of [`p3p`]: clears `out` and appends the solutions.
pub fn p3p_into(bearings: &[Unit<Vector3<f64>>; 3], points: &[Point3<f64>; 3], out: &mut Vec<Isometry3<f64>>) {
    out.clear();
    let y = [bearings[0].into_inner(), bearings[1].into_inner(), bearings[2].into_inner()];
    let x = [points[0].coords, points[1].coords, points[2].coords];

    let d12 = x[0] - x[1];
    let d13 = x[0] - x[2];
    let d23 = x[1] - x[2];
    let a12 = d12.norm_squared();
    let a13 = d13.norm_squared();
    let a23 = d23.norm_squared();
    let b12 = y[0].dot(&y[1]);
    let b13 = y[0].dot(&y[2]);
    let b23 = y[1].dot(&y[2]);

    // World triangle frame (Eq. 22); singular for collinear / coincident points.
    let xx = Matrix3::from_columns(&[d12, d13, d12.cross(&d13)]);
    let scale = a12.max(a13).max(a23);
    if scale.is_nan() || scale <= 0.0 || xx.determinant().abs() <= 1e-12 * scale * scale * scale {
        return;
    }
    let Some(xx_inv) = xx.try_inverse() else {
        return;
    };

    // Eq. 9-10: the two conics D1, D2 (rows/cols ordered λ1, λ2, λ3).
    let d1 = Matrix3::new(a23, -a23 * b12, 0.0, -a23 * b12, a23 - a12, a12 * b23, 0.0, a12 * b23, -a12);
    let d2 = Matrix3::new(a23, 0.0, -a23 * b13, 0.0, -a13, a13 * b23, -a23 * b13, a13 * b23, a23 - a13);

    // Eq. 12: det(D1 + γ D2) = c3 γ³ + c2 γ² + c1 γ + c0 via adjugate columns.
    let adj = |m: &Matrix3<f64>| {
        Matrix3::from_columns(&[
            m.column(1).cross(&m.column(2)),
            m.column(2).cross(&m.column(0)),
            m.column(0).cross(&m.column(1)),
        ])
    };
    let dx1 = adj(&d1);
    let dx2 = adj(&d2);
    let c3 = d2.column(0).dot(&dx2.column(0));
    let c2 = d1.component_mul(&dx2).sum();
    let c1 = d2.component_mul(&dx1).sum();
    let c0 = d1.column(0).dot(&dx1.column(0));
    if c3.abs() < 1e-300 {
        return;
    }
    let Some(gamma) = cubic_root(c2 / c3, c1 / c3, c0 / c3) else {
        return;
    };

    let d0 = d1 + d2 * gamma;
    let Some((e, sig1, sig2)) = eig3x3_known0(&d0) else {
        return;
    };
    let ratio = -sig2 / sig1;
    if ratio.is_nan() || ratio < 0.0 {
        return;
    }
    let mut s = ratio.sqrt();
    const TOL_ROOT: f64 = 1e-12;

    for _ in 0..2 {
        // Eq. 16: line [u1 u2 u3]·λ = 0.
        let u1 = e[(0, 0)] - s * e[(0, 1)];
        let u2 = e[(1, 0)] - s * e[(1, 1)];
        let u3 = e[(2, 0)] - s * e[(2, 1)];
        let switch12 = u1.abs() < u2.abs();
        let (qa, qb, qc, w0, w1) = if switch12 {
            // λ2 = w0 λ1 + w1 λ3, quadratic in τ = λ3/λ1 (from the λ1-λ3 equation).
            let w0 = -u1 / u2;
            let w1 = -u3 / u2;
            (
                -a13 * w1 * w1 + 2.0 * a13 * b23 * w1 - a13 + a23,
                2.0 * a13 * b23 * w0 - 2.0 * a23 * b13 - 2.0 * a13 * w0 * w1,
                -a13 * w0 * w0 + a23,
                w0,
                w1,
            )
        } else {
            // λ1 = w0 λ2 + w1 λ3, quadratic in τ = λ3/λ2 (Eq. 19-21, default case).
            let w0 = -u2 / u1;
            let w1 = -u3 / u1;
            (
                (a13 - a12) * w1 * w1 + 2.0 * a12 * b13 * w1 - a12,
                -2.0 * a13 * b12 * w1 + 2.0 * a12 * b13 * w0 - 2.0 * w0 * w1 * (a12 - a13),
                (a13 - a12) * w0 * w0 - 2.0 * a13 * b12 * w0 + a13,
                w0,
                w1,
            )
        };
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= -TOL_ROOT && qa != 0.0 {
            let sq = disc.max(0.0).sqrt();
            let mut tau = if qb > 0.0 { 2.0 * qc / (-qb - sq) } else { 2.0 * qc / (-qb + sq) };
            for _ in 0..2 {
                if tau > 0.0 && tau.is_finite() {
                    let lambdas = if switch12 {
                        let l1 = (a13 / (tau * (tau - 2.0 * b13) + 1.0)).sqrt();
                        let l3 = tau * l1;
                        [l1, w0 * l1 + w1 * l3, l3]
                    } else {
                        let l2 = (a23 / (tau * (tau - 2.0 * b23) + 1.0)).sqrt();
                        let l3 = tau * l2;
                        [w0 * l2 + w1 * l3, l2, l3]
                    };
                    if lambdas.iter().all(|l| *l > 0.0 && l.is_finite()) {
                        let l = refine_lambdas(lambdas, [a12, a13, a23], [b12, b13, b23]);
                        if let Some(pose) = pose_from_lambdas(&y, &x, &l, &xx_inv) {
                            out.push(pose);
                        }
                    }
                }
                if disc < TOL_ROOT {
                    break; // double root
                }
                tau = qc / (qa * tau);
            }
        }
        s = -s;
    }
}

/// One real root of `γ³ + b γ² + c γ + d` (closed form, then one Newton step; paper §3.4).
fn cubic_root(b: f64, c: f64, d: f64) -> Option<f64> {
    let p = c - b * b / 3.0;
    let q = (2.0 * b * b * b - 9.0 * b * c) / 27.0 + d;
    let disc = q * q / 4.0 + p * p * p / 27.0;
    let mut g = if disc > 0.0 {
        let sd = disc.sqrt();
        (-0.5 * q + sd).cbrt() + (-0.5 * q - sd).cbrt() - b / 3.0
    } else {
        let arg = (3.0 * q / (2.0 * p) * (-3.0 / p).sqrt()).clamp(-1.0, 1.0);
        2.0 * (-p / 3.0).sqrt() * (arg.acos() / 3.0).cos() - b / 3.0
    };
    let f = ((g + b) * g + c) * g + d;
    let df = (3.0 * g + 2.0 * b) * g + c;
    if df != 0.0 {
        g -= f / df;
    }
    g.is_finite().then_some(g)
}

/// Eigen-decomposition of a symmetric 3×3 matrix with a known zero eigenvalue
/// (paper §3.5, Eq. 14-15). Returns the eigenvectors of the two non-zero
/// eigenvalues (columns 0, 1) with `|σ1| >= |σ2|`.
fn eig3x3_known0(m: &Matrix3<f64>) -> Option<(Matrix3<f64>, f64, f64)> {
    let p1 = -m[(0, 0)] - m[(1, 1)] - m[(2, 2)];
    let p0 = -m[(0, 1)] * m[(0, 1)] - m[(0, 2)] * m[(0, 2)] - m[(1, 2)] * m[(1, 2)]
        + m[(0, 0)] * (m[(1, 1)] + m[(2, 2)])
        + m[(1, 1)] * m[(2, 2)];
    let disc = (p1 * p1 / 4.0 - p0).max(0.0).sqrt();
    let mut sig1 = -p1 / 2.0 + disc;
    let mut sig2 = -p1 / 2.0 - disc;
    if sig1.abs() < sig2.abs() {
        std::mem::swap(&mut sig1, &mut sig2);
    }
    let mut e = Matrix3::zeros();
    for (col, sig) in [(0usize, sig1), (1usize, sig2)] {
        let c = sig * sig + m[(0, 0)] * m[(1, 1)] - sig * (m[(0, 0)] + m[(1, 1)]) - m[(0, 1)] * m[(0, 1)];
        let a1 = (sig * m[(0, 2)] + m[(0, 1)] * m[(1, 2)] - m[(0, 2)] * m[(1, 1)]) / c;
        let a2 = (sig * m[(1, 2)] + m[(0, 1)] * m[(0, 2)] - m[(0, 0)] * m[(1, 2)]) / c;
        let n = 1.0 / (1.0 + a1 * a1 + a2 * a2).sqrt();
        e[(0, col)] = a1 * n;
        e[(1, col)] = a2 * n;
        e[(2, col)] = n;
    }
    (e.iter().all(|v| v.is_finite()) && sig1 != 0.0).then_some((e, sig1, sig2))
}

/// Gauss-Newton refinement of the depths on the three distance equations (paper §3.8).
pub(crate) fn refine_lambdas(mut l: [f64; 3], a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let [a12, a13, a23] = a;
    let [b12, b13, b23] = b;
    for _ in 0..5 {
        let r1 = l[0] * l[0] - 2.0 * l[0] * l[1] * b12 + l[1] * l[1] - a12;
        let r2 = l[0] * l[0] - 2.0 * l[0] * l[2] * b13 + l[2] * l[2] - a13;
        let r3 = l[1] * l[1] - 2.0 * l[1] * l[2] * b23 + l[2] * l[2] - a23;
        if r1.abs() + r2.abs() + r3.abs() < 1e-16 * (a12 + a13 + a23) {
            break;
        }
        let x11 = l[0] - l[1] * b12;
        let x12 = l[1] - l[0] * b12;
        let x21 = l[0] - l[2] * b13;
        let x23 = l[2] - l[0] * b13;
        let x32 = l[1] - l[2] * b23;
        let x33 = l[2] - l[1] * b23;
        let det = x11 * x23 * x32 + x12 * x21 * x33;
        if det.abs() < 1e-300 {
            break;
        }
        // Closed-form inverse of the sparse Jacobian (half of it, hence 0.5).
        let dj = 0.5 / det;
        let n0 = l[0] + (-x23 * x32 * r1 - x12 * x33 * r2 + x12 * x23 * r3) * dj;
        let n1 = l[1] + (-x21 * x33 * r1 + x11 * x33 * r2 - x11 * x23 * r3) * dj;
        let n2 = l[2] + (x21 * x32 * r1 - x11 * x32 * r2 - x12 * x21 * r3) * dj;
        if !(n0.is_finite() && n1.is_finite() && n2.is_finite()) {
            break;
        }
        l = [n0, n1, n2];
    }
    l
}

/// Pose from depths (paper Eq. 22-24): `R = Y X⁻¹`, `t = λ₁y₁ − R x₁`.
fn pose_from_lambdas(
    y: &[Vector3<f64>; 3],
    x: &[Vector3<f64>; 3],
    l: &[f64; 3],
    xx_inv: &Matrix3<f64>,
) -> Option<Isometry3<f64>> {
    let v1 = y[0] * l[0] - y[1] * l[1];
    let v2 = y[0] * l[0] - y[2] * l[2];
    let yy = Matrix3::from_columns(&[v1, v2, v1.cross(&v2)]);
    let r = yy * xx_inv;
    if !r.iter().all(|v| v.is_finite()) {
        return None;
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = y[0] * l[0] - q * x[0];
    Some(Isometry3::from_parts(Translation3::from(t), q))
}
