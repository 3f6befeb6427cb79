//! The position hint by visibility (issue 16): a device near the hint can use
//! an anchor when the anchor's 3D points could be seen from there — within
//! reach of the hint's ball and on the side of the surface they were seen
//! from — wherever the anchor's reference camera stood. Every anchor the
//! hint removes is counted under the filter that removed it, so the answer
//! can say why no anchor was left.

use std::sync::Arc;

use nalgebra::{Point3, Vector3};

use crate::CandidateAnchor;

/// Farthest a device is assumed to see an anchor's points from, metres
/// (the thesis's headset and robot cameras resolve features to ~10 m).
pub const DEFAULT_REACH_M: f64 = 10.0;

/// A rough device position in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionHint {
    pub position: Point3<f64>,
    /// How far the device may be from `position`, metres.
    pub radius_m: f64,
    /// How far a device sees, metres ([`DEFAULT_REACH_M`]).
    pub reach_m: f64,
}

/// How many anchors each filter of a hint removed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HintReport {
    /// Anchors considered.
    pub anchors: usize,
    /// Points farther than reach from every position of the hint's ball.
    pub out_of_reach: usize,
    /// Points seen from the other side of their surface.
    pub facing_away: usize,
    /// Anchors without points.
    pub no_points: usize,
}

impl HintReport {
    /// Why no anchor is left, naming the filters that removed them.
    pub fn message(&self, hint: &PositionHint) -> String {
        let mut parts = Vec::new();
        if self.out_of_reach > 0 {
            parts.push(format!(
                "{} have their points more than {:.0} m (reach) from every position within {:.1} m of the hint",
                self.out_of_reach, hint.reach_m, hint.radius_m
            ));
        }
        if self.facing_away > 0 {
            parts.push(format!("{} show surfaces that face away from the hint", self.facing_away));
        }
        if self.no_points > 0 {
            parts.push(format!("{} have no 3D points", self.no_points));
        }
        format!(
            "position hint: none of the map's {} anchors of this feature type could be seen from near the hint: {}",
            self.anchors,
            parts.join("; ")
        )
    }
}

/// Smallest share of an anchor's points that must be visible from near the
/// hint for the anchor to be a candidate.
pub const MIN_VISIBLE_SHARE: f64 = 0.3;

/// The anchors whose points could be seen from near `hint` (at least
/// [`MIN_VISIBLE_SHARE`] of them within reach and on the side of their
/// surface the reference camera saw them from: the angle between the
/// directions from the point to the hint and to the reference camera under
/// 90°, the hint's radius allowed for), and what the filters removed.
pub fn visible_from(
    anchors: Vec<Arc<CandidateAnchor>>,
    hint: &PositionHint,
) -> (Vec<Arc<CandidateAnchor>>, HintReport) {
    let mut report = HintReport { anchors: anchors.len(), ..Default::default() };
    let kept = anchors
        .into_iter()
        .filter(|a| {
            let pts = &a.features.points;
            if pts.is_empty() {
                report.no_points += 1;
                return false;
            }
            let cam = Point3::from(a.map_from_ref.isometry().translation.vector);
            let (mut near, mut seen) = (0usize, 0usize);
            for p in pts {
                let x = a.map_from_ref * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                let to_hint: Vector3<f64> = hint.position - x;
                let d = to_hint.norm();
                if d - hint.radius_m > hint.reach_m {
                    continue;
                }
                near += 1;
                // Moving the hint by its radius towards the camera's side may bring it in front.
                let to_cam = (cam - x).try_normalize(1e-9).unwrap_or_else(Vector3::z);
                if d <= hint.radius_m || to_hint.dot(&to_cam) > -hint.radius_m {
                    seen += 1;
                }
            }
            let need = (MIN_VISIBLE_SHARE * pts.len() as f64).ceil() as usize;
            if near < need {
                report.out_of_reach += 1;
                false
            } else if seen < need {
                report.facing_away += 1;
                false
            } else {
                true
            }
        })
        .collect();
    (kept, report)
}
