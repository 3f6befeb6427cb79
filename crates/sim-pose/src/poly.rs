//! Tiny fixed-capacity univariate polynomials (degree ≤ 8) and a robust real
//! root finder on an interval, used by the generalized P3P solver.
//!
//! Roots are isolated by recursion on the derivative: the real roots of `p′`
//! split the interval into pieces on which `p` is monotone, so each piece holds
//! at most one root, found by safeguarded Newton–bisection. This is the
//! classical derivative-based isolation (e.g. Collins & Loos; used for
//! minimal solvers in Kukelova et al. and PoseLib's Sturm alternative).

/// Maximum supported degree.
pub(crate) const MAX_DEG: usize = 8;

/// Polynomial `Σ c[i] xⁱ` with `c.len() == MAX_DEG + 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Poly {
    pub c: [f64; MAX_DEG + 1],
    pub deg: usize,
}

impl Poly {
    /// Polynomial from ascending coefficients (at most `MAX_DEG + 1`).
    pub fn new(coeffs: &[f64]) -> Self {
        let mut c = [0.0; MAX_DEG + 1];
        let n = coeffs.len().min(MAX_DEG + 1);
        c[..n].copy_from_slice(&coeffs[..n]);
        Self { c, deg: n.saturating_sub(1) }
    }

    pub fn constant(v: f64) -> Self {
        Self::new(&[v])
    }

    pub fn eval(&self, x: f64) -> f64 {
        let mut acc = 0.0;
        for i in (0..=self.deg).rev() {
            acc = acc * x + self.c[i];
        }
        acc
    }

    /// Value and derivative (Horner).
    fn eval_d(&self, x: f64) -> (f64, f64) {
        let mut p = 0.0;
        let mut dp = 0.0;
        for i in (0..=self.deg).rev() {
            dp = dp * x + p;
            p = p * x + self.c[i];
        }
        (p, dp)
    }

    pub fn mul(&self, o: &Poly) -> Poly {
        let deg = (self.deg + o.deg).min(MAX_DEG);
        let mut c = [0.0; MAX_DEG + 1];
        for i in 0..=self.deg {
            for j in 0..=o.deg {
                if i + j <= MAX_DEG {
                    c[i + j] += self.c[i] * o.c[j];
                }
            }
        }
        Poly { c, deg }
    }

    pub fn add(&self, o: &Poly) -> Poly {
        let deg = self.deg.max(o.deg);
        let mut c = [0.0; MAX_DEG + 1];
        for (i, ci) in c.iter_mut().enumerate().take(deg + 1) {
            *ci = self.c[i] + o.c[i];
        }
        Poly { c, deg }
    }

    pub fn sub(&self, o: &Poly) -> Poly {
        self.add(&o.scale(-1.0))
    }

    pub fn scale(&self, s: f64) -> Poly {
        let mut r = *self;
        for ci in r.c.iter_mut() {
            *ci *= s;
        }
        r
    }

    fn derivative(&self) -> Poly {
        let mut c = [0.0; MAX_DEG + 1];
        for i in 1..=self.deg {
            c[i - 1] = self.c[i] * i as f64;
        }
        Poly { c, deg: self.deg.saturating_sub(1) }
    }

    /// Drops (relatively) negligible leading coefficients.
    fn trimmed(&self) -> Poly {
        let mut r = *self;
        let max = r.c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        while r.deg > 0 && r.c[r.deg].abs() <= 1e-14 * max {
            r.c[r.deg] = 0.0;
            r.deg -= 1;
        }
        r
    }

    /// Real roots in `[lo, hi]`, ascending, written to `out`; returns the count.
    pub fn real_roots(&self, lo: f64, hi: f64, out: &mut [f64; MAX_DEG]) -> usize {
        let p = self.trimmed();
        let scale = p.c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if scale == 0.0 || lo.is_nan() || hi.is_nan() || lo >= hi {
            return 0;
        }
        roots_rec(&p.scale(1.0 / scale), lo, hi, out)
    }
}

fn roots_rec(p: &Poly, lo: f64, hi: f64, out: &mut [f64; MAX_DEG]) -> usize {
    if p.deg == 0 {
        return 0;
    }
    if p.deg == 1 {
        if p.c[1] == 0.0 {
            return 0;
        }
        let r = -p.c[0] / p.c[1];
        if r >= lo && r <= hi {
            out[0] = r;
            return 1;
        }
        return 0;
    }
    let mut crit = [0.0; MAX_DEG];
    let nc = roots_rec(&p.derivative(), lo, hi, &mut crit);
    let mut n = 0;
    let mut a = lo;
    let mut fa = p.eval(a);
    let tol_val = 1e-13;
    for (k, &b) in crit[..nc].iter().chain(std::iter::once(&hi)).enumerate() {
        let fb = p.eval(b);
        if fa == 0.0 {
            push(out, &mut n, a);
        } else if fa * fb < 0.0 {
            push(out, &mut n, bracketed(p, a, b, fa));
        } else if k < nc && fb.abs() < tol_val {
            // Touching (double) root at a critical point.
            push(out, &mut n, b);
        }
        a = b;
        fa = fb;
    }
    if fa == 0.0 {
        push(out, &mut n, hi);
    }
    n
}

fn push(out: &mut [f64; MAX_DEG], n: &mut usize, v: f64) {
    if *n < MAX_DEG && (*n == 0 || (v - out[*n - 1]).abs() > 1e-15 * (1.0 + v.abs())) {
        out[*n] = v;
        *n += 1;
    }
}

/// Safeguarded Newton-bisection for a sign-changing bracket `[a, b]`.
fn bracketed(p: &Poly, mut a: f64, mut b: f64, fa: f64) -> f64 {
    let sa = fa.signum();
    let mut x = 0.5 * (a + b);
    for _ in 0..100 {
        let (f, df) = p.eval_d(x);
        if f == 0.0 {
            return x;
        }
        if f.signum() == sa {
            a = x;
        } else {
            b = x;
        }
        let newton = x - f / df;
        let next = if df != 0.0 && newton > a && newton < b { newton } else { 0.5 * (a + b) };
        if (next - x).abs() <= 1e-15 * (1.0 + x.abs()) || (b - a) <= 1e-15 * (1.0 + a.abs()) {
            return next;
        }
        x = next;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_roots_of_product() {
        let roots = [0.3, 1.0, 1.7, 2.5, 4.0, 5.5, 6.1, 7.9];
        let mut p = Poly::constant(2.0);
        for r in roots {
            p = p.mul(&Poly::new(&[-r, 1.0]));
        }
        let mut out = [0.0; MAX_DEG];
        let n = p.real_roots(0.0, 10.0, &mut out);
        assert_eq!(n, 8);
        for (a, b) in roots.iter().zip(out.iter()) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }
}
