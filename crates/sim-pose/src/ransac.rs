//! Generic LO-RANSAC over a minimal solver.
//!
//! Implements RANSAC (Fischler & Bolles, CACM 1981; thesis Ch. 4 "P3P RANSAC"
//! and Ch. 5 §MSL, refs. [121, 149]) with
//! * MSAC scoring (Torr & Zisserman 2000): `Σᵢ min(eᵢ², t²)`;
//! * the adaptive stopping rule `N = log(1 − p) / log(1 − wˢ)` (Fischler &
//!   Bolles 1981; Hartley & Zisserman 2004 §4.7.1) from the current best inlier
//!   ratio `w`, the confidence `p` and the sample size `s`, capped by `max_iterations`;
//! * local optimisation of every new best model (Chum, Matas & Kittler, *Locally
//!   Optimized RANSAC*, DAGM 2003 — the "iterative" LO variant with a shrinking
//!   inlier threshold `k·t → t`, cf. Lebeda, Matas & Chum, BMVC 2012).
//!
//! The engine is deterministic for a given seed.

use rand::SeedableRng;
use rand::rngs::StdRng;

/// A minimal-solver problem for [`lo_ransac`].
pub trait Estimator {
    /// Model type (e.g. a pose).
    type Model: Clone;
    /// Number of data points drawn per minimal sample.
    fn sample_size(&self) -> usize;
    /// Number of data points.
    fn num_data(&self) -> usize;
    /// Cheap rejection of degenerate samples before solving (default: none).
    fn is_sample_degenerate(&self, _sample: &[usize]) -> bool {
        false
    }
    /// Appends all models consistent with the minimal sample to `models`.
    fn minimal_solve(&self, sample: &[usize], models: &mut Vec<Self::Model>);
    /// Writes the error of every datum under `model` (same units as the
    /// threshold; `f64::INFINITY` when undefined) into `out` (`out.len() == num_data()`).
    fn errors(&self, model: &Self::Model, out: &mut [f64]);
    /// Non-minimal fit of `model` to the given inlier indices (local optimisation).
    fn local_optimize(&self, model: &Self::Model, inliers: &[usize]) -> Option<Self::Model>;
}

/// Parameters of [`lo_ransac`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacConfig {
    /// Inlier threshold on the error (same units as [`Estimator::errors`]).
    pub threshold: f64,
    /// Desired probability of drawing at least one all-inlier sample, in (0, 1).
    pub confidence: f64,
    /// Hard cap on the number of iterations.
    pub max_iterations: usize,
    /// Minimum number of iterations before the adaptive rule may stop.
    pub min_iterations: usize,
    /// Number of local-optimisation rounds per new best model (0 disables LO).
    pub lo_steps: usize,
    /// Initial threshold multiplier `k` of the iterative LO (`k·t → t`).
    pub lo_threshold_multiplier: f64,
    /// Random seed.
    pub seed: u64,
}

impl Default for RansacConfig {
    fn default() -> Self {
        Self {
            threshold: 1.0,
            confidence: 0.999,
            max_iterations: 10_000,
            min_iterations: 0,
            lo_steps: 4,
            lo_threshold_multiplier: 3.0,
            seed: 0,
        }
    }
}

/// Output of [`lo_ransac`].
#[derive(Debug, Clone)]
pub struct RansacResult<M> {
    /// Best model.
    pub model: M,
    /// Inlier mask of `model` at the threshold.
    pub inliers: Vec<bool>,
    /// Number of inliers.
    pub num_inliers: usize,
    /// MSAC score (lower is better).
    pub score: f64,
    /// Number of RANSAC iterations (samples drawn).
    pub iterations: usize,
    /// Number of local optimisations run.
    pub lo_runs: usize,
}

/// Number of samples needed so that, with probability `confidence`, at least one
/// is outlier-free given inlier ratio `w` and sample size `s`.
pub fn required_iterations(w: f64, s: usize, confidence: f64, max_iterations: usize) -> usize {
    if w >= 1.0 {
        return 1;
    }
    let ws = w.powi(s as i32);
    let denom = (1.0 - ws).ln();
    if denom.is_nan() || denom >= 0.0 {
        return max_iterations;
    }
    let n = ((1.0 - confidence).ln() / denom).ceil();
    if !n.is_finite() || n > max_iterations as f64 { max_iterations } else { (n as usize).max(1) }
}

fn msac(errors: &[f64], t2: f64) -> (f64, usize) {
    let mut score = 0.0;
    let mut count = 0;
    for e in errors {
        let e2 = e * e;
        if e2 < t2 {
            score += e2;
            count += 1;
        } else {
            score += t2;
        }
    }
    (score, count)
}

fn inlier_indices(errors: &[f64], threshold: f64, out: &mut Vec<usize>) {
    out.clear();
    out.extend(errors.iter().enumerate().filter(|(_, e)| **e < threshold).map(|(i, _)| i));
}

/// Runs LO-RANSAC. Returns `None` when no sample produced a model or the
/// configuration is invalid (non-positive threshold, confidence outside (0, 1),
/// fewer data than the sample size).
pub fn lo_ransac<E: Estimator>(est: &E, cfg: &RansacConfig) -> Option<RansacResult<E::Model>> {
    let n = est.num_data();
    let s = est.sample_size();
    if n < s
        || s == 0
        || cfg.threshold.is_nan()
        || cfg.threshold <= 0.0
        || cfg.confidence.is_nan()
        || cfg.confidence <= 0.0
        || cfg.confidence >= 1.0
    {
        return None;
    }
    let t2 = cfg.threshold * cfg.threshold;
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let mut models = Vec::with_capacity(8);
    let mut errors = vec![0.0; n];
    let mut inl = Vec::with_capacity(n);
    let mut best: Option<(E::Model, f64, usize)> = None;
    let mut needed = cfg.max_iterations;
    let mut iterations = 0;
    let mut lo_runs = 0;

    while iterations < cfg.max_iterations && (iterations < needed || iterations < cfg.min_iterations) {
        iterations += 1;
        let sample = rand::seq::index::sample(&mut rng, n, s).into_vec();
        if est.is_sample_degenerate(&sample) {
            continue;
        }
        models.clear();
        est.minimal_solve(&sample, &mut models);
        for m in models.drain(..) {
            est.errors(&m, &mut errors);
            let (score, count) = msac(&errors, t2);
            if best.as_ref().is_some_and(|(_, bs, _)| score >= *bs) {
                continue;
            }
            let mut cand = (m, score, count);
            // LO only when the inlier count improves (Chum et al. 2003: "the LO step
            // is applied only when a new maximum of support is found").
            let best_count = best.as_ref().map_or(0, |b| b.2);
            if cfg.lo_steps > 0 && count > s && count > best_count {
                lo_runs += 1;
                cand = local_optimization(est, cand, cfg, &mut errors, &mut inl);
            }
            needed = required_iterations(cand.2 as f64 / n as f64, s, cfg.confidence, cfg.max_iterations);
            best = Some(cand);
        }
    }
    let (model, score, num_inliers) = best?;
    est.errors(&model, &mut errors);
    let inliers: Vec<bool> = errors.iter().map(|e| e * e < t2).collect();
    Some(RansacResult { model, inliers, num_inliers, score, iterations, lo_runs })
}

/// Iterative LO (Chum et al. 2003): refit on inliers at a threshold shrinking
/// from `k·t` to `t`, keeping the refit only if its MSAC score improves.
fn local_optimization<E: Estimator>(
    est: &E,
    start: (E::Model, f64, usize),
    cfg: &RansacConfig,
    errors: &mut [f64],
    inl: &mut Vec<usize>,
) -> (E::Model, f64, usize) {
    let t2 = cfg.threshold * cfg.threshold;
    let mut best = start;
    let k = cfg.lo_threshold_multiplier.max(1.0);
    let steps = cfg.lo_steps;
    for step in 0..steps {
        let mult = if steps > 1 { k - (k - 1.0) * step as f64 / (steps - 1) as f64 } else { 1.0 };
        est.errors(&best.0, errors);
        inlier_indices(errors, cfg.threshold * mult, inl);
        if inl.len() <= est.sample_size() {
            break;
        }
        let Some(m) = est.local_optimize(&best.0, inl) else {
            break;
        };
        est.errors(&m, errors);
        let (score, count) = msac(errors, t2);
        if score < best.1 {
            best = (m, score, count);
        } else if mult <= 1.0 {
            break;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iteration_formula() {
        // 50% inliers, s = 3, p = 0.99 → 35 iterations.
        assert_eq!(required_iterations(0.5, 3, 0.99, 10_000), 35);
        assert_eq!(required_iterations(0.0, 3, 0.99, 500), 500);
        assert_eq!(required_iterations(1.0, 3, 0.99, 500), 1);
    }
}
