//! The localization solver shared by SSL, rig MSL and panoramas (thesis
//! Eq. 4.4 `SSL_Q`, Eq. 5.2-5.3): rank anchors by global descriptor, match
//! each query view against its top anchors, lift anchor points into the map
//! (`X^{m_r} = T_{c_r}^{m_r} X^{c_r}`, Eq. 5.1), and estimate the rig pose with
//! `sim_pose::estimate_pose` (P3P for central queries, gP3P for non-central
//! rigs, LO-RANSAC + LM minimising the re-projection error of Eq. 5.3 over all
//! views `K^{qi} T_{m_q}^{c_qi} T_{m_r}^{m_q} X^{m_r}` of Eq. 5.2), then grade
//! the result.
//!
//! Anchors are added adaptively ("use several retrieved anchors jointly when
//! one is not enough", issue 4): round `r` matches every view against its
//! `r`-th ranked anchor and solves over all matches so far; the solve stops
//! at the first round whose pose is localized with at least
//! [`SolveOptions::confident_inliers`] inliers, else the last round (all
//! `max_anchors` anchors jointly) gives the verdict.

use std::sync::Arc;

use nalgebra::{Point3, Unit, Vector3};
use sim_features::{AnchorFeatures, Features, GlobalDescriptor, MatchOptions, match_descriptors};
use sim_geometry::{CamRef, MapRef, Transform};
use sim_pose::{Camera, Observation, PoseError, RansacOptions, estimate_pose};

use crate::retrieval::Retriever;
use crate::{Error, Rig};

/// Why a query was not localized.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Failure {
    /// No anchor of the query's feature type (near the position hint).
    NoCandidateAnchors,
    TooFewMatches,
    TooFewInliers,
    /// Inliers, but nearly collinear points.
    DegenerateGeometry,
    HighReprojectionError,
}

/// An anchor as the solver needs it (decoded once, cached by name + version).
#[derive(Debug, Clone)]
pub struct CandidateAnchor {
    /// `sites/{site}/maps/{map}/anchors/{anchor}`.
    pub name: String,
    pub version: i64,
    /// `T_{c_r}^{m_r}`.
    pub map_from_ref: Transform<MapRef, CamRef>,
    /// Frame names of the reference pose (`from` = camera, `to` = map).
    pub ref_frame: String,
    pub map_frame: String,
    pub features: AnchorFeatures,
    pub global: GlobalDescriptor,
}

/// One query image: its features, undistorted bearings and its camera in the rig.
#[derive(Debug, Clone)]
pub struct QueryView {
    pub features: Features,
    pub bearings: Vec<Unit<Vector3<f64>>>,
    /// Its `rig_from_camera` is `T_{c_qi}^{m_q}` for rigs, the face rotation
    /// for panoramas, identity for a single image.
    pub camera: Camera,
}

/// Default [`SolveOptions::confident_inliers`] (chosen on the TUM bench, BENCHMARKS.md).
pub const CONFIDENT_INLIERS: usize = 150;

/// Acceptance thresholds.
#[derive(Debug, Clone, Copy)]
pub struct SolveOptions {
    /// Most anchors matched per query view (top of the retrieval ranking).
    pub max_anchors: usize,
    /// Stop adding anchors once a localized pose has this many inliers
    /// (`usize::MAX`: always match all `max_anchors`).
    pub confident_inliers: usize,
    /// RANSAC inlier threshold, pixels.
    pub threshold_px: f64,
    pub min_matches: usize,
    pub min_inliers: usize,
    /// Smallest inliers / matches ratio.
    pub min_inlier_ratio: f64,
    /// Largest RMS reprojection error over the inliers, pixels.
    pub max_rms_px: f64,
}

impl SolveOptions {
    /// For rigs and panoramas (MSL): every view matches all its
    /// `max_anchors` top anchors, no early stop. Their speed has no goal and
    /// their accuracy gains from the extra anchors (demo panorama: 2.4 cm with
    /// the early stop, 1.0 cm without).
    pub fn multi_view() -> Self {
        Self { confident_inliers: usize::MAX, ..Self::default() }
    }
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            max_anchors: 3,
            confident_inliers: CONFIDENT_INLIERS,
            threshold_px: 2.0,
            min_matches: 30,
            min_inliers: 20,
            min_inlier_ratio: 0.1,
            max_rms_px: 1.5,
        }
    }
}

/// The outcome of a solve: a verdict plus what it was based on.
#[derive(Debug, Clone)]
pub struct Solution {
    /// `None` = localized.
    pub failure: Option<Failure>,
    pub message: String,
    /// `T_{m_r}^{rig}` (rig-from-map), when a pose was estimated at all; for a
    /// rig whose cameras are posed in the device map this is the alignment
    /// `T_{m_r}^{m_q}` itself (Eq. 5.3).
    pub rig_from_map: Option<Transform<Rig, MapRef>>,
    /// Anchors with inliers, most inliers first: (anchor, inliers).
    pub used: Vec<(Arc<CandidateAnchor>, usize)>,
    pub matches: usize,
    pub inliers: usize,
    pub rms_px: f64,
    /// Anchors matched (over all views), including those without inliers.
    pub anchors_matched: usize,
}

impl Solution {
    fn failed(failure: Failure, message: String, matches: usize) -> Self {
        Self {
            failure: Some(failure),
            message,
            rig_from_map: None,
            used: vec![],
            matches,
            inliers: 0,
            rms_px: 0.0,
            anchors_matched: 0,
        }
    }

    pub fn localized(&self) -> bool {
        self.failure.is_none()
    }
}

/// Localizes the rig of `views` against `anchors`, ranking them with a VLAD
/// vocabulary trained on `anchors` for this call (see [`solve_with`]).
pub fn solve(views: &[QueryView], anchors: &[Arc<CandidateAnchor>], opts: &SolveOptions) -> Result<Solution, Error> {
    solve_with(views, anchors, &Retriever::train(anchors)?, opts)
}

/// Localizes the rig of `views` against `anchors`: per view, up to
/// `opts.max_anchors` best anchors by `retriever` are matched (ratio + mutual
/// check), one more per view and round, and all views' matches so far are
/// solved jointly each round until the pose is confident (module doc).
pub fn solve_with(
    views: &[QueryView],
    anchors: &[Arc<CandidateAnchor>],
    retriever: &Retriever,
    opts: &SolveOptions,
) -> Result<Solution, Error> {
    if anchors.is_empty() {
        return Ok(Solution::failed(
            Failure::NoCandidateAnchors,
            "the map has no anchors of this feature type (near the position hint)".into(),
            0,
        ));
    }
    let mut ranked: Vec<Vec<usize>> = Vec::with_capacity(views.len());
    for v in views {
        ranked.push(if v.features.is_empty() {
            Vec::new()
        } else {
            retriever.rank(&v.features.descriptors, v.features.kind, anchors, opts.max_anchors.max(1))?
        });
    }
    let rounds = ranked.iter().map(Vec::len).max().unwrap_or(0);
    if rounds == 0 {
        return Ok(Solution::failed(
            Failure::NoCandidateAnchors,
            "no anchor is comparable with the query features".into(),
            0,
        ));
    }
    let mut m = Matches::default();
    let mut sol = None;
    for r in 0..rounds {
        for (ci, v) in views.iter().enumerate() {
            if let Some(&ai) = ranked[ci].get(r) {
                m.add(ci, v, ai, &anchors[ai]);
            }
        }
        let last = r + 1 == rounds;
        // Too few matches yet: more anchors may still bring enough.
        if !last && m.obs.len() < opts.min_matches {
            continue;
        }
        let s = solve_matches(views, anchors, &m, opts)?;
        if last || (s.localized() && s.inliers >= opts.confident_inliers) {
            sol = Some(s);
            break;
        }
    }
    Ok(sol.unwrap_or_else(|| Solution::failed(Failure::TooFewMatches, "no anchor was matched".into(), 0)))
}

/// Correspondences gathered so far: observations and the anchor of each.
#[derive(Default)]
struct Matches {
    obs: Vec<Observation>,
    obs_anchor: Vec<usize>,
    anchors_matched: usize,
}

impl Matches {
    /// Matches view `ci` against anchor `ai`; an anchor with incompatible
    /// descriptors (another feature type) is skipped.
    fn add(&mut self, ci: usize, v: &QueryView, ai: usize, a: &CandidateAnchor) {
        let Ok(ms) = match_descriptors(&v.features.descriptors, &a.features.descriptors, &MatchOptions::default())
        else {
            return;
        };
        self.anchors_matched += 1;
        for m in ms {
            let p = a.features.points[m.train as usize];
            // Eq. 5.1: X^{m_r} = T_{c_r}^{m_r} X^{c_r}.
            let pw = a.map_from_ref * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            self.obs.push(Observation { camera: ci, bearing: v.bearings[m.query as usize], point: pw });
            self.obs_anchor.push(ai);
        }
    }
}

/// Robust pose over the matches gathered so far, graded by `opts`.
fn solve_matches(
    views: &[QueryView],
    anchors: &[Arc<CandidateAnchor>],
    m: &Matches,
    opts: &SolveOptions,
) -> Result<Solution, Error> {
    let (obs, obs_anchor) = (&m.obs, &m.obs_anchor);
    let n = obs.len();
    if n < opts.min_matches {
        let mut s =
            Solution::failed(Failure::TooFewMatches, format!("{n} matches, need at least {}", opts.min_matches), n);
        s.anchors_matched = m.anchors_matched;
        return Ok(s);
    }
    let cameras: Vec<Camera> = views.iter().map(|v| v.camera).collect();
    let ransac = RansacOptions {
        threshold: opts.threshold_px,
        min_inliers: opts.min_inliers,
        max_iterations: 2000,
        ..Default::default()
    };
    let est = match estimate_pose(&cameras, obs, &ransac) {
        Ok(e) => e,
        Err(e) => {
            let f = match e {
                PoseError::TooFewCorrespondences { .. } => Failure::TooFewMatches,
                PoseError::Degenerate(_) => Failure::DegenerateGeometry,
                PoseError::TooFewInliers { .. } | PoseError::NoModel => Failure::TooFewInliers,
                other => return Err(Error::Internal(format!("pose estimation: {other}"))),
            };
            let mut s = Solution::failed(f, format!("pose estimation over {n} matches: {e}"), n);
            s.anchors_matched = m.anchors_matched;
            return Ok(s);
        }
    };
    let mut per = vec![0usize; anchors.len()];
    for (i, &inl) in est.inliers.iter().enumerate() {
        if inl {
            per[obs_anchor[i]] += 1;
        }
    }
    let mut used: Vec<(Arc<CandidateAnchor>, usize)> =
        per.iter().enumerate().filter(|(_, c)| **c > 0).map(|(i, c)| (anchors[i].clone(), *c)).collect();
    used.sort_by_key(|u| std::cmp::Reverse(u.1));
    let ratio = est.num_inliers as f64 / n as f64;
    let (failure, message) = if est.num_inliers < opts.min_inliers || ratio < opts.min_inlier_ratio {
        (
            Some(Failure::TooFewInliers),
            format!(
                "{} inliers of {n} matches (ratio {ratio:.2}); need {} and ratio {:.2}",
                est.num_inliers, opts.min_inliers, opts.min_inlier_ratio
            ),
        )
    } else if est.degenerate {
        (
            Some(Failure::DegenerateGeometry),
            format!("{} inliers but their geometry is weak (nearly collinear points)", est.num_inliers),
        )
    } else if est.rms_error.is_nan() || est.rms_error > opts.max_rms_px {
        (
            Some(Failure::HighReprojectionError),
            format!("inlier RMS {:.2} px exceeds {:.2} px", est.rms_error, opts.max_rms_px),
        )
    } else {
        (
            None,
            format!(
                "localized: {} inliers of {n} matches, RMS {:.2} px, {} anchors",
                est.num_inliers,
                est.rms_error,
                used.len()
            ),
        )
    };
    Ok(Solution {
        failure,
        message,
        rig_from_map: Some(Transform::from_isometry(est.rig_from_world)),
        used,
        matches: n,
        inliers: est.num_inliers,
        rms_px: est.rms_error,
        anchors_matched: m.anchors_matched,
    })
}
