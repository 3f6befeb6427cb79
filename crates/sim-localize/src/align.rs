//! Spatial alignment of a localized device (thesis Eq. 4.3) and its
//! recomputation after a loop closure (§4.3), without re-matching.
//!
//! Eq. 4.3 itself is [`sim_geometry::frames::alignment_from_query_pose`]; this
//! module only supplies its inputs: the query pose in the reference map from a
//! solve, or from a stored observation and the anchor's current pose.

use std::collections::HashMap;

use sim_geometry::frames::alignment_from_query_pose;
use sim_geometry::{CamQuery, CamRef, MapQuery, MapRef, Transform};

use crate::Rig;
use crate::solve::Solution;

/// A localized query in the reference map.
#[derive(Debug, Clone)]
pub struct Placement {
    /// `T_{c_q}^{m_r}`: the reported query camera in the reference map.
    pub map_from_query: Transform<MapRef, CamQuery>,
    /// Eq. 4.3 `T_{m_q}^{m_r}` (the device map into the reference map), when
    /// the device's own pose `T_{c_q}^{m_q}` is known.
    pub alignment: Option<Transform<MapRef, MapQuery>>,
    /// Name of the reference map frame (that of the anchor with most inliers).
    pub map_frame: String,
}

/// What a query saw of one anchor: `T_{c_q}^{c_r}`, the relative pose that a
/// loop closure leaves unchanged (§4.3), and the inliers it had there.
#[derive(Debug, Clone, PartialEq)]
pub struct AnchorObservation {
    /// The anchor's name.
    pub anchor: String,
    /// `T_{c_q}^{c_r}`: the query camera in the anchor's reference camera.
    pub query_in_anchor: Transform<CamRef, CamQuery>,
    pub inliers: usize,
}

impl Solution {
    /// Places the reported query camera, `query_in_rig` = `T_{c_q}^{rig}`
    /// (identity for SSL and panoramas, the first camera's `T_{c_q0}^{m_q}`
    /// for rigs), with `local` = `T_{c_q}^{m_q}` when the device tracks itself.
    /// `None` unless localized.
    pub fn place(
        &self,
        query_in_rig: &Transform<Rig, CamQuery>,
        local: Option<&Transform<MapQuery, CamQuery>>,
    ) -> Option<Placement> {
        let (Some(rig_from_map), Some((first, _))) = (self.rig_from_map, self.used.first()) else { return None };
        if !self.localized() {
            return None;
        }
        let map_from_query = rig_from_map.inverse() * *query_in_rig;
        Some(Placement {
            map_from_query,
            alignment: local.map(|l| alignment_from_query_pose(&map_from_query, l)),
            map_frame: first.map_frame.clone(),
        })
    }

    /// One observation per anchor with inliers, most inliers first:
    /// `T_{c_q}^{c_r} = (T_{c_r}^{m_r})^-1 T_{c_q}^{m_r}`.
    pub fn observations(&self, map_from_query: &Transform<MapRef, CamQuery>) -> Vec<AnchorObservation> {
        self.used
            .iter()
            .map(|(a, n)| AnchorObservation {
                anchor: a.name.clone(),
                query_in_anchor: a.map_from_ref.inverse() * *map_from_query,
                inliers: *n,
            })
            .collect()
    }
}

/// A stored alignment recomputed from its observations.
#[derive(Debug, Clone)]
pub struct Recomputed {
    /// New `T_{m_q}^{m_r}`.
    pub alignment: Transform<MapRef, MapQuery>,
    /// New `T_{c_q}^{m_r}`.
    pub map_from_query: Transform<MapRef, CamQuery>,
    /// The anchor whose observation defined it.
    pub anchor: String,
}

/// Recomputes an alignment (§4.3) with the current anchor poses `T_{c_r}^{m_r}`
/// (`poses`, by anchor name) from the stored `T_{c_q}^{m_q}` (`local`) and
/// `observations`: the observation with the most inliers among the anchors
/// with a known pose defines `T_{c_q}^{m_r} = T_{c_r}^{m_r} T_{c_q}^{c_r}`, and
/// Eq. 4.3 gives the alignment. (The most trusted single anchor is used
/// instead of a mean: after a loop closure the anchors of one alignment may
/// move inconsistently, and a mean of inconsistent rigid poses is no better
/// than its best member.) `None` when no observed anchor has a known pose.
pub fn recompute(
    local: &Transform<MapQuery, CamQuery>,
    observations: &[AnchorObservation],
    poses: &HashMap<String, Transform<MapRef, CamRef>>,
) -> Option<Recomputed> {
    let o = observations.iter().filter(|o| poses.contains_key(&o.anchor)).max_by_key(|o| o.inliers)?;
    let map_from_query = poses[&o.anchor] * o.query_in_anchor;
    Some(Recomputed {
        alignment: alignment_from_query_pose(&map_from_query, local),
        map_from_query,
        anchor: o.anchor.clone(),
    })
}
