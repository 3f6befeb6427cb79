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
use sim_features::{
    AnchorFeatures, FeatureKind, Features, GlobalDescriptor, GlueInput, LighterGlue, MatchOptions, match_descriptors,
};
use sim_geometry::{CamRef, MapRef, Transform};
use sim_pose::{Camera, Observation, PoseError, RansacOptions, estimate_pose};

use crate::check::{self, FocalCheck, UNCHECKED_CONFIDENCE};
use crate::retrieval::Retriever;
use crate::{Error, Rig};

/// Why a query was not localized.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Failure {
    /// No anchor of the query's feature type (that could be seen from near
    /// the position hint: the message names the filter).
    NoCandidateAnchors,
    TooFewMatches,
    TooFewInliers,
    /// Inliers, but nearly collinear points.
    DegenerateGeometry,
    HighReprojectionError,
    /// The correspondences support another focal length than the given one
    /// (wrong intrinsics: the pose would be confidently wrong).
    IntrinsicsMismatch,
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
    /// Image `(width, height)`, pixels (the learned matcher needs it).
    pub image_size: (u32, u32),
    pub bearings: Vec<Unit<Vector3<f64>>>,
    /// Its `rig_from_camera` is `T_{c_qi}^{m_q}` for rigs, the face rotation
    /// for panoramas, identity for a single image.
    pub camera: Camera,
}

/// Default [`SolveOptions::confident_inliers`] (chosen on the TUM bench, BENCHMARKS.md).
pub const CONFIDENT_INLIERS: usize = 150;

/// How a query view is matched to an anchor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Matcher {
    /// Brute-force nearest neighbours with ratio and mutual check.
    #[default]
    MutualNn,
    /// LighterGlue (XFeat only; mutual NN for other features).
    LighterGlue,
    /// Mutual NN, and LighterGlue where it finds fewer than
    /// [`GLUE_FALLBACK_MATCHES`] matches with an anchor (XFeat only).
    Auto,
}

/// Below this many mutual-NN matches with an anchor, [`Matcher::Auto`] asks LighterGlue.
pub const GLUE_FALLBACK_MATCHES: usize = 100;

/// Acceptance thresholds.
#[derive(Debug, Clone, Copy)]
pub struct SolveOptions {
    /// How views are matched to anchors.
    pub matcher: Matcher,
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
    /// Check the given focal length against the correspondences
    /// ([`crate::check`]); off for cubemap faces, whose focal length is exact.
    pub check_intrinsics: bool,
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
            matcher: Matcher::MutualNn,
            max_anchors: 3,
            confident_inliers: CONFIDENT_INLIERS,
            threshold_px: 2.0,
            min_matches: 30,
            min_inliers: 20,
            min_inlier_ratio: 0.1,
            max_rms_px: 1.5,
            check_intrinsics: true,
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
    /// What the correspondences say about the focal length, when checked.
    pub focal: Option<FocalCheck>,
    /// 1 = every self-check passed; lower when one could not be made (a
    /// scene too planar to check the focal length); 0 when not localized.
    pub confidence: f64,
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
            focal: None,
            confidence: 0.0,
        }
    }

    /// Not localized: no anchor is a candidate, for the reason in `message`.
    pub fn no_candidates(message: String) -> Self {
        Self::failed(Failure::NoCandidateAnchors, message, 0)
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
    solve_matching(views, anchors, retriever, opts, None)
}

/// [`solve_with`] with the LighterGlue model `glue` for [`SolveOptions::matcher`]
/// (without it, every view is matched by mutual NN).
pub fn solve_matching(
    views: &[QueryView],
    anchors: &[Arc<CandidateAnchor>],
    retriever: &Retriever,
    opts: &SolveOptions,
    glue: Option<&LighterGlue>,
) -> Result<Solution, Error> {
    if anchors.is_empty() {
        return Ok(Solution::failed(
            Failure::NoCandidateAnchors,
            "the map has no anchors of this feature type".into(),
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
                m.add(ci, v, ai, &anchors[ai], opts.matcher, glue);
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
    fn add(
        &mut self,
        ci: usize,
        v: &QueryView,
        ai: usize,
        a: &CandidateAnchor,
        how: Matcher,
        glue: Option<&LighterGlue>,
    ) {
        let glued = || {
            let glue =
                glue.filter(|_| v.features.kind == FeatureKind::XFeat && a.features.kind == FeatureKind::XFeat)?;
            let q = GlueInput {
                keypoints: &v.features.keypoints,
                descriptors: &v.features.descriptors,
                size: v.image_size,
            };
            let t = GlueInput {
                keypoints: &a.features.keypoints,
                descriptors: &a.features.descriptors,
                size: (a.features.image_width, a.features.image_height),
            };
            match glue.match_features(&q, &t) {
                Ok(ms) => Some(ms),
                Err(e) => {
                    tracing::warn!(anchor = %a.name, error = %e, "LighterGlue failed; mutual NN instead");
                    None
                }
            }
        };
        let nn = || match_descriptors(&v.features.descriptors, &a.features.descriptors, &MatchOptions::default()).ok();
        let ms = match how {
            Matcher::MutualNn => nn(),
            Matcher::LighterGlue => glued().or_else(nn),
            Matcher::Auto => match nn() {
                Some(ms) if ms.len() >= GLUE_FALLBACK_MATCHES => Some(ms),
                few => match glued() {
                    Some(g) if g.len() > few.as_ref().map_or(0, Vec::len) => Some(g),
                    _ => few,
                },
            },
        };
        let Some(ms) = ms else { return };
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
    // The focal length is checked only for a pose that passes everything else.
    let passes = est.num_inliers >= opts.min_inliers
        && ratio >= opts.min_inlier_ratio
        && !est.degenerate
        && est.rms_error <= opts.max_rms_px;
    let focal = (opts.check_intrinsics && passes).then(|| check::focal(&cameras, obs, &est, &ransac)).flatten();
    let (failure, mut message) = if est.num_inliers < opts.min_inliers || ratio < opts.min_inlier_ratio {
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
    } else if let Some(f) = focal.filter(|f| f.mismatch) {
        (
            Some(Failure::IntrinsicsMismatch),
            format!(
                "the matches support a focal length of {:.0} ± {:.1} px, the request gives fx = {:.0} px ({:+.0} %): \
                 check the camera intrinsics ({} inliers, RMS {:.2} px with the given ones)",
                f.estimated_px,
                f.sd_px,
                f.given_px,
                100.0 * f.relative_error(),
                est.num_inliers,
                est.rms_error
            ),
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
    let confidence = match (failure, focal) {
        (Some(_), _) => 0.0,
        (None, Some(f)) if f.observable => 1.0,
        (None, _) => {
            message.push_str(&match focal {
                Some(f) => format!(
                    "; the scene is too planar to check the focal length (fx {:.0} px ± {:.0} %): \
                     the pose is only as right as the given intrinsics",
                    f.given_px,
                    100.0 * f.sd_px / f.estimated_px
                ),
                None if opts.check_intrinsics => "; the focal length could not be checked".into(),
                None => String::new(),
            });
            if focal.is_some() || opts.check_intrinsics { UNCHECKED_CONFIDENCE } else { 1.0 }
        }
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
        focal,
        confidence,
    })
}
