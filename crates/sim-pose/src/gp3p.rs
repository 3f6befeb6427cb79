//! Generalized P3P for non-central cameras (multi-camera rigs).
//!
//! Given three rays `oᵢ + λᵢ dᵢ` in the rig frame and their world points
//! `Xᵢ`, find the rig-from-world pose `T_r_w` with `oᵢ + λᵢdᵢ = T_r_w Xᵢ`.
//!
//! Method: the distance-preservation ("generalized Grunert") formulation of
//! Chen & Chang, *On pose recovery for generalized visual sensors*, IEEE
//! TPAMI 26(7), 2004 — the depths satisfy three quadrics
//! `|oᵢ − oⱼ + λᵢdᵢ − λⱼdⱼ|² = |Xᵢ − Xⱼ|²`, whose Bézout bound of 8 matches the
//! 8 solutions of Nistér & Stewénius (*A minimal solution to the generalised
//! 3-point pose problem*, JMIV 2007). We eliminate exactly: substituting the
//! (1,2) and (1,3) quadrics into the (2,3) one gives a bilinear relation
//! `λ₃ = −(Bλ₂ + D)/(Aλ₂ + C)`; inserting it back and taking the Sylvester
//! resultant in `λ₂` yields a univariate **octic in λ₁**, solved on the
//! physically feasible interval by derivative-based root isolation
//! (`poly` module). Each root is back-substituted, polished with Newton on
//! the three quadrics, and the pose is recovered by aligning the two
//! (congruent) triangles as in Lambda Twist Eq. 22-24.

use crate::poly::{MAX_DEG, Poly};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};

/// Solves the generalized P3P problem.
///
/// `origins[i]`/`directions[i]` describe ray `i` in the rig frame and
/// `points[i]` its world point. Returns up to 8 rig-from-world poses with
/// positive depths along every ray; degenerate configurations (collinear or
/// coincident points, parallel rays) return an empty vector.
pub fn gp3p(
    origins: [Point3<f64>; 3],
    directions: [Unit<Vector3<f64>>; 3],
    points: [Point3<f64>; 3],
) -> Vec<Isometry3<f64>> {
    let mut out = Vec::with_capacity(8);
    gp3p_into(&origins, &directions, &points, &mut out);
    out
}

/// Allocation-free variant of [`gp3p`]: clears `out` and appends the solutions.
pub fn gp3p_into(
    origins: &[Point3<f64>; 3],
    directions: &[Unit<Vector3<f64>>; 3],
    points: &[Point3<f64>; 3],
    out: &mut Vec<Isometry3<f64>>,
) {
    out.clear();
    let x = [points[0].coords, points[1].coords, points[2].coords];
    let d = [directions[0].into_inner(), directions[1].into_inner(), directions[2].into_inner()];
    let dx12 = x[0] - x[1];
    let dx13 = x[0] - x[2];
    let a_raw = [dx12.norm_squared(), dx13.norm_squared(), (x[1] - x[2]).norm_squared()];
    let s2 = a_raw[0].max(a_raw[1]).max(a_raw[2]);
    if !(s2 > 0.0 && s2.is_finite()) {
        return;
    }
    let xx = Matrix3::from_columns(&[dx12, dx13, dx12.cross(&dx13)]);
    if xx.determinant().abs() <= 1e-12 * s2 * s2 * s2 {
        return;
    }
    let Some(xx_inv) = xx.try_inverse() else {
        return;
    };

    // Normalise lengths so that the largest triangle side is 1.
    let s = s2.sqrt();
    let inv_s = 1.0 / s;
    let a12 = a_raw[0] / s2;
    let a13 = a_raw[1] / s2;
    let a23 = a_raw[2] / s2;
    let o12 = (origins[0] - origins[1]) * inv_s;
    let o13 = (origins[0] - origins[2]) * inv_s;
    let o23 = (origins[1] - origins[2]) * inv_s;
    let b12 = d[0].dot(&d[1]);
    let b13 = d[0].dot(&d[2]);
    let b23 = d[1].dot(&d[2]);

    // Feasible λ1 range: P1(λ1) must be within √a1j of ray j.
    let mut hi = f64::INFINITY;
    for (j, (a1j, o1j)) in [(a12, o12), (a13, o13)].into_iter().enumerate() {
        let sin = d[0].cross(&d[j + 1]).norm();
        if sin > 1e-9 {
            hi = hi.min((a1j.sqrt() + o1j.norm()) / sin);
        }
    }
    if !hi.is_finite() {
        return;
    }
    hi = hi * 1.01 + 1e-9;

    // Quadrics (1,2) and (1,3) as monic quadratics in λ2 (resp. λ3) with
    // coefficients polynomial in λ1.
    let beta12 = Poly::new(&[-2.0 * d[1].dot(&o12), -2.0 * b12]);
    let gamma12 = Poly::new(&[o12.norm_squared() - a12, 2.0 * d[0].dot(&o12), 1.0]);
    let beta13 = Poly::new(&[-2.0 * d[2].dot(&o13), -2.0 * b13]);
    let gamma13 = Poly::new(&[o13.norm_squared() - a13, 2.0 * d[0].dot(&o13), 1.0]);
    // Quadric (2,3) reduced to A λ2 λ3 + B λ2 + C λ3 + D = 0.
    let a = Poly::constant(-2.0 * b23);
    let b = Poly::constant(2.0 * d[1].dot(&o23)).sub(&beta12);
    let c = Poly::constant(-2.0 * d[2].dot(&o23)).sub(&beta13);
    let dd = Poly::constant(o23.norm_squared() - a23).sub(&gamma12).sub(&gamma13);
    // λ3 = -(Bλ2 + D)/(Aλ2 + C) into quadric (1,3): q2 λ2² + q1 λ2 + q0 = 0.
    let q2 = b.mul(&b).sub(&beta13.mul(&a).mul(&b)).add(&gamma13.mul(&a).mul(&a));
    let q1 =
        b.mul(&dd).scale(2.0).sub(&beta13.mul(&b.mul(&c).add(&a.mul(&dd)))).add(&gamma13.mul(&a).mul(&c).scale(2.0));
    let q0 = dd.mul(&dd).sub(&beta13.mul(&c).mul(&dd)).add(&gamma13.mul(&c).mul(&c));
    // Sylvester resultant of (λ2² + β12 λ2 + γ12) and (q2 λ2² + q1 λ2 + q0) in λ2.
    let u = q0.sub(&q2.mul(&gamma12));
    let v = q1.sub(&q2.mul(&beta12));
    let w = beta12.mul(&q0).sub(&q1.mul(&gamma12));
    let res = u.mul(&u).sub(&v.mul(&w));

    let mut roots = [0.0; MAX_DEG];
    let n = res.real_roots(0.0, hi, &mut roots);
    let aa = [a12, a13, a23];
    for &l1 in &roots[..n] {
        if l1 <= 0.0 {
            continue;
        }
        let l2s = quad_roots(beta12.eval(l1), gamma12.eval(l1));
        let l3s = quad_roots(beta13.eval(l1), gamma13.eval(l1));
        let mut best: Option<([f64; 3], f64)> = None;
        for l2 in l2s.into_iter().flatten() {
            for l3 in l3s.into_iter().flatten() {
                let r = eq(&o23, &d[1], &d[2], l2, l3, a23).abs();
                if best.is_none_or(|(_, br)| r < br) {
                    best = Some(([l1, l2, l3], r));
                }
            }
        }
        let Some((l0, r0)) = best else { continue };
        if r0 > 1e-3 {
            continue;
        }
        let Some(l) = polish(l0, &[o12, o13, o23], &d, &aa) else {
            continue;
        };
        if l.iter().any(|v| *v <= 0.0) {
            continue;
        }
        let p: [Vector3<f64>; 3] = std::array::from_fn(|i| origins[i].coords + d[i] * (l[i] * s));
        let e12 = p[0] - p[1];
        let e13 = p[0] - p[2];
        let yy = Matrix3::from_columns(&[e12, e13, e12.cross(&e13)]);
        let r = yy * xx_inv;
        if !r.iter().all(|v| v.is_finite()) {
            continue;
        }
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        let t = p[0] - q * x[0];
        out.push(Isometry3::from_parts(Translation3::from(t), q));
    }
}

/// Real roots of `x² + b x + c` (tolerating a slightly negative discriminant).
fn quad_roots(b: f64, c: f64) -> [Option<f64>; 2] {
    let disc = b * b - 4.0 * c;
    if disc < -1e-9 {
        return [None, None];
    }
    let sq = disc.max(0.0).sqrt();
    [Some(0.5 * (-b + sq)), Some(0.5 * (-b - sq))]
}

/// Residual of the (i, j) distance quadric.
#[inline]
fn eq(oij: &Vector3<f64>, di: &Vector3<f64>, dj: &Vector3<f64>, li: f64, lj: f64, aij: f64) -> f64 {
    (oij + di * li - dj * lj).norm_squared() - aij
}

/// Newton polishing of the three distance quadrics.
fn polish(mut l: [f64; 3], o: &[Vector3<f64>; 3], d: &[Vector3<f64>; 3], a: &[f64; 3]) -> Option<[f64; 3]> {
    const PAIRS: [(usize, usize); 3] = [(0, 1), (0, 2), (1, 2)];
    let mut fmax = f64::INFINITY;
    for _ in 0..6 {
        let mut f = Vector3::zeros();
        let mut jac = Matrix3::zeros();
        for (k, &(i, j)) in PAIRS.iter().enumerate() {
            let diff = o[k] + d[i] * l[i] - d[j] * l[j];
            f[k] = diff.norm_squared() - a[k];
            jac[(k, i)] = 2.0 * diff.dot(&d[i]);
            jac[(k, j)] = -2.0 * diff.dot(&d[j]);
        }
        fmax = f.amax();
        if fmax < 1e-15 {
            break;
        }
        let step = jac.lu().solve(&f)?;
        l = [l[0] - step[0], l[1] - step[1], l[2] - step[2]];
    }
    (fmax < 1e-8 && l.iter().all(|v| v.is_finite())).then_some(l)
}
