//! The change between two inspections of one structure: defects matched by
//! element, defect type and 3D proximity/overlap, each pair or singleton
//! classified (new, grown, shrunk, unchanged, no longer seen).
//!
//! Candidate pairs come from PostGIS: same defect type, same element (or
//! both without one), geometries within `max_distance_m` in 3D
//! (`ST_3DDWithin` on the n-D GiST index; a box is compared by its extent,
//! since its stored faces are a surface, not a solid). Each candidate gets an
//! overlap score, the IoU of the two axis-aligned 3D boxes padded by
//! [`PAD_M`] (so flat and point defects have a volume). Pairs are then taken
//! greedily, best first — higher overlap, then smaller distance, then smaller
//! centre distance, then annotation ids —, each annotation at most once: the
//! same stored data always gives the same matching. Annotations without
//! geometry are never matched.

use std::cmp::Ordering;

use sim_kit::names::{InSite, InspectionName};
use sqlx::Row;

use crate::Store;
use crate::annotations::{AnnotationGeometry, AnnotationRow, COLS, JOIN, decode};
use crate::inspections::InspectionRow;
use crate::wkb::P3;

/// Padding of the boxes whose IoU is the overlap score, metres.
pub const PAD_M: f64 = 0.01;
/// Most annotations one inspection of a comparison may have.
pub const MAX_ANNOTATIONS: usize = 50_000;
/// Sizes below these never count as a change (measurement noise floors).
const MIN_AREA_DELTA_M2: f64 = 1e-4;
const MIN_LENGTH_DELTA_M: f64 = 1e-3;
const MIN_WIDTH_DELTA_MM: f64 = 0.05;

/// Matching thresholds; [`Thresholds::default`] are the API's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Largest 3D distance between the geometries of one defect, metres.
    pub max_distance_m: f64,
    /// Least overlap score of a pair, 0..1.
    pub min_overlap: f64,
    /// Relative size change that counts as grown/shrunk.
    pub size_tolerance: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Thresholds { max_distance_m: 0.10, min_overlap: 0.0, size_tolerance: 0.10 }
    }
}

/// How a defect changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum ChangeKind {
    New,
    Grown,
    Shrunk,
    Unchanged,
    NoLongerSeen,
}

/// One pair or singleton of the comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct DefectChange {
    pub kind: ChangeKind,
    pub baseline: Option<AnnotationRow>,
    pub current: Option<AnnotationRow>,
    /// 3D distance and overlap score of a pair (0 for singletons).
    pub distance_m: f64,
    pub overlap: f64,
}

impl DefectChange {
    /// The annotation that is there (the current one, else the baseline's).
    pub fn either(&self) -> &AnnotationRow {
        match (&self.current, &self.baseline) {
            (Some(c), _) => c,
            (None, Some(b)) => b,
            (None, None) => unreachable!("a change has at least one annotation"),
        }
    }
}

/// The comparison of `inspection` with its `baseline`.
#[derive(Debug, Clone)]
pub struct InspectionChanges {
    pub inspection: InspectionRow,
    pub baseline: InspectionRow,
    pub thresholds: Thresholds,
    /// Pairs and new defects by current annotation name, then the defects no
    /// longer seen by baseline annotation name.
    pub changes: Vec<DefectChange>,
}

impl InspectionChanges {
    /// How many changes are of `kind`.
    pub fn count(&self, kind: ChangeKind) -> usize {
        self.changes.iter().filter(|c| c.kind == kind).count()
    }
}

/// Why a comparison cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    #[error(transparent)]
    Store(#[from] crate::Error),
    /// The two inspections are of different structures.
    #[error("baseline: {baseline} is of {baseline_structure}, {inspection} of {structure}")]
    DifferentStructures { inspection: String, structure: String, baseline: String, baseline_structure: String },
    /// The two inspections use maps of different frames.
    #[error("baseline: {baseline} uses frame {baseline_frame:?}, {inspection} frame {frame:?}")]
    DifferentFrames { inspection: String, frame: String, baseline: String, baseline_frame: String },
    /// The baseline is the inspection itself.
    #[error("baseline: must differ from inspection {0}")]
    SameInspection(String),
    /// No baseline was named and the structure has no earlier inspection.
    #[error("baseline: {structure} has no inspection before {inspection}")]
    NoEarlierInspection { inspection: String, structure: String },
    /// An inspection has more annotations than a comparison takes.
    #[error("{inspection} has more than {max} annotations")]
    TooLarge { inspection: String, max: usize },
}

/// An axis-aligned box `(min, max)`.
type Aabb = (P3, P3);

/// The extent of a geometry.
pub fn extent(g: &AnnotationGeometry) -> Aabb {
    match g {
        AnnotationGeometry::Point(p) => (*p, *p),
        AnnotationGeometry::Box { min, max, .. } => (*min, *max),
        AnnotationGeometry::Boundary { exterior, .. } => {
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            for p in exterior {
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            (lo, hi)
        }
    }
}

/// IoU of two boxes, each padded by `pad` on every side.
pub fn padded_iou(a: &Aabb, b: &Aabb, pad: f64) -> f64 {
    let mut inter = 1.0;
    let mut va = 1.0;
    let mut vb = 1.0;
    for k in 0..3 {
        let (alo, ahi) = (a.0[k] - pad, a.1[k] + pad);
        let (blo, bhi) = (b.0[k] - pad, b.1[k] + pad);
        inter *= (ahi.min(bhi) - alo.max(blo)).max(0.0);
        va *= ahi - alo;
        vb *= bhi - blo;
    }
    let union = va + vb - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

fn centre_distance(a: &Aabb, b: &Aabb) -> f64 {
    (0..3).map(|k| ((a.0[k] + a.1[k]) / 2.0 - (b.0[k] + b.1[k]) / 2.0).powi(2)).sum::<f64>().sqrt()
}

/// Whether `after` differs from `before` by more than `tol` (relative) and
/// the noise floor `floor` (absolute): `Some(Greater)` grown, `Some(Less)`
/// shrunk, `None` within tolerance.
fn size_change(before: f64, after: f64, tol: f64, floor: f64) -> Option<Ordering> {
    let delta = after - before;
    (delta.abs() > floor && delta.abs() > tol * before.abs().max(after.abs())).then(|| delta.total_cmp(&0.0))
}

/// Grown if any size grew beyond the tolerance or the condition state
/// worsened; shrunk if a size shrank and none grew and the condition did not
/// worsen; unchanged otherwise.
pub fn classify(before: &AnnotationRow, after: &AnnotationRow, tol: f64) -> ChangeKind {
    let changes = [
        size_change(before.area_m2, after.area_m2, tol, MIN_AREA_DELTA_M2),
        size_change(before.length_m, after.length_m, tol, MIN_LENGTH_DELTA_M),
        size_change(before.max_width_mm, after.max_width_mm, tol, MIN_WIDTH_DELTA_MM),
    ];
    let worse = before.condition_state > 0 && after.condition_state > before.condition_state;
    if worse || changes.contains(&Some(Ordering::Greater)) {
        ChangeKind::Grown
    } else if changes.contains(&Some(Ordering::Less)) {
        ChangeKind::Shrunk
    } else {
        ChangeKind::Unchanged
    }
}

/// A candidate pair: indexes into baseline and current, 3D distance.
#[derive(Debug, Clone, Copy)]
pub struct Candidate {
    pub baseline: usize,
    pub current: usize,
    pub distance_m: f64,
}

/// The greedy one-to-one matching and classification (module docs).
pub fn match_defects(
    baseline: Vec<AnnotationRow>,
    current: Vec<AnnotationRow>,
    candidates: &[Candidate],
    t: &Thresholds,
) -> Vec<DefectChange> {
    let ext = |r: &AnnotationRow| r.geometry.as_ref().map(extent);
    let be: Vec<_> = baseline.iter().map(ext).collect();
    let ce: Vec<_> = current.iter().map(ext).collect();
    let mut scored: Vec<(Candidate, f64, f64)> = candidates
        .iter()
        .filter_map(|c| {
            let (Some(b), Some(a)) = (be[c.baseline].as_ref(), ce[c.current].as_ref()) else { return None };
            let overlap = padded_iou(b, a, PAD_M);
            (overlap >= t.min_overlap && c.distance_m <= t.max_distance_m).then(|| (*c, overlap, centre_distance(b, a)))
        })
        .collect();
    scored.sort_by(|(x, xo, xc), (y, yo, yc)| {
        yo.total_cmp(xo)
            .then(x.distance_m.total_cmp(&y.distance_m))
            .then(xc.total_cmp(yc))
            .then_with(|| baseline[x.baseline].name.annotation().cmp(baseline[y.baseline].name.annotation()))
            .then_with(|| current[x.current].name.annotation().cmp(current[y.current].name.annotation()))
    });
    let mut base_of: Vec<Option<(usize, f64, f64)>> = vec![None; current.len()];
    let mut base_used = vec![false; baseline.len()];
    for (c, overlap, _) in scored {
        if base_used[c.baseline] || base_of[c.current].is_some() {
            continue;
        }
        base_used[c.baseline] = true;
        base_of[c.current] = Some((c.baseline, c.distance_m, overlap));
    }
    let mut baseline: Vec<Option<AnnotationRow>> = baseline.into_iter().map(Some).collect();
    let mut out = Vec::with_capacity(current.len() + baseline.len());
    let mut current: Vec<(usize, AnnotationRow)> = current.into_iter().enumerate().collect();
    current.sort_by(|(_, x), (_, y)| x.name.annotation().cmp(y.name.annotation()));
    for (i, cur) in current {
        out.push(match base_of[i] {
            Some((b, distance_m, overlap)) => {
                let before = baseline[b].take();
                let kind = before.as_ref().map_or(ChangeKind::New, |bf| classify(bf, &cur, t.size_tolerance));
                DefectChange { kind, baseline: before, current: Some(cur), distance_m, overlap }
            }
            None => DefectChange {
                kind: ChangeKind::New,
                baseline: None,
                current: Some(cur),
                distance_m: 0.0,
                overlap: 0.0,
            },
        });
    }
    let mut gone: Vec<AnnotationRow> = baseline.into_iter().flatten().collect();
    gone.sort_by(|x, y| x.name.annotation().cmp(y.name.annotation()));
    out.extend(gone.into_iter().map(|b| DefectChange {
        kind: ChangeKind::NoLongerSeen,
        baseline: Some(b),
        current: None,
        distance_m: 0.0,
        overlap: 0.0,
    }));
    out
}

/// Candidate pairs of the two inspections (module docs). `$1` site, `$2`
/// baseline, `$3` current, `$4` distance.
const CANDIDATES: &str = "WITH b AS (SELECT * FROM annotations WHERE site_id = $1 AND inspection_id = $2 \
     AND geometry IS NOT NULL), c AS (SELECT * FROM annotations WHERE site_id = $1 AND inspection_id = $3 \
     AND geometry IS NOT NULL) \
     SELECT b.id AS base_id, c.id AS cur_id, CASE WHEN b.geometry_kind = 'box' OR c.geometry_kind = 'box' THEN \
     sqrt(power(greatest(ST_XMin(b.geometry) - ST_XMax(c.geometry), ST_XMin(c.geometry) - ST_XMax(b.geometry), 0), 2) \
     + power(greatest(ST_YMin(b.geometry) - ST_YMax(c.geometry), ST_YMin(c.geometry) - ST_YMax(b.geometry), 0), 2) \
     + power(greatest(ST_ZMin(b.geometry) - ST_ZMax(c.geometry), ST_ZMin(c.geometry) - ST_ZMax(b.geometry), 0), 2)) \
     ELSE ST_3DDistance(b.geometry, c.geometry) END AS distance \
     FROM b JOIN c ON b.defect_type = c.defect_type \
     AND b.element_structure_id IS NOT DISTINCT FROM c.element_structure_id \
     AND b.element_id IS NOT DISTINCT FROM c.element_id \
     AND b.geometry &&& ST_Expand(c.geometry, $4, $4, $4)";

impl Store {
    /// The latest inspection of the structure of `current` that started
    /// before it (start time, else create time; ties by create time, id).
    pub async fn previous_inspection(&self, current: &InspectionRow) -> Result<Option<InspectionRow>, crate::Error> {
        let id: Option<String> = sqlx::query_scalar(
            "SELECT p.id FROM inspections p, inspections c WHERE c.site_id = $1 AND c.id = $2 \
             AND p.site_id = c.site_id AND p.structure_id = c.structure_id AND p.id <> c.id \
             AND (COALESCE(p.start_time, p.create_time), p.create_time, p.id) \
               < (COALESCE(c.start_time, c.create_time), c.create_time, c.id) \
             ORDER BY COALESCE(p.start_time, p.create_time) DESC, p.create_time DESC, p.id DESC LIMIT 1",
        )
        .bind(current.name.site())
        .bind(current.name.inspection())
        .fetch_optional(&self.pool)
        .await?;
        match id {
            Some(id) => Ok(Some(self.get_inspection(&current.name.site_name().inspection(id)?).await?)),
            None => Ok(None),
        }
    }

    /// Every annotation of inspection `name`, at most [`MAX_ANNOTATIONS`].
    async fn all_annotations(&self, name: &InspectionName) -> Result<Vec<AnnotationRow>, CompareError> {
        let sql = format!(
            "SELECT {COLS} FROM annotations a{JOIN} WHERE a.site_id = $1 AND a.inspection_id = $2 ORDER BY a.id LIMIT $3"
        );
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql))
            .bind(name.site())
            .bind(name.inspection())
            .bind(i64::try_from(MAX_ANNOTATIONS + 1).unwrap_or(i64::MAX))
            .fetch_all(&self.pool)
            .await
            .map_err(crate::Error::from)?;
        if rows.len() > MAX_ANNOTATIONS {
            return Err(CompareError::TooLarge { inspection: name.to_string(), max: MAX_ANNOTATIONS });
        }
        Ok(rows.iter().map(decode).collect::<crate::Result<Vec<_>>>()?)
    }

    /// Compares inspection `name` with `baseline` (default: the previous
    /// inspection of its structure).
    pub async fn compare_inspections(
        &self,
        name: &InspectionName,
        baseline: Option<&InspectionName>,
        t: &Thresholds,
    ) -> Result<InspectionChanges, CompareError> {
        let inspection = self.get_inspection(name).await?;
        let baseline = match baseline {
            Some(b) if b == name => return Err(CompareError::SameInspection(name.to_string())),
            Some(b) => self.get_inspection(b).await?,
            None => self.previous_inspection(&inspection).await?.ok_or_else(|| CompareError::NoEarlierInspection {
                inspection: name.to_string(),
                structure: inspection.structure.to_string(),
            })?,
        };
        if baseline.structure != inspection.structure {
            return Err(CompareError::DifferentStructures {
                inspection: name.to_string(),
                structure: inspection.structure.to_string(),
                baseline: baseline.name.to_string(),
                baseline_structure: baseline.structure.to_string(),
            });
        }
        let frame = self.inspection_frame(name).await?;
        let baseline_frame = self.inspection_frame(&baseline.name).await?;
        if let (Some(f), Some(bf)) = (&frame, &baseline_frame)
            && f != bf
        {
            return Err(CompareError::DifferentFrames {
                inspection: name.to_string(),
                frame: f.clone(),
                baseline: baseline.name.to_string(),
                baseline_frame: bf.clone(),
            });
        }
        let before = self.all_annotations(&baseline.name).await?;
        let after = self.all_annotations(name).await?;
        let index = |rows: &[AnnotationRow]| -> std::collections::HashMap<String, usize> {
            rows.iter().enumerate().map(|(i, r)| (r.name.annotation().to_string(), i)).collect()
        };
        let (bi, ci) = (index(&before), index(&after));
        let rows = sqlx::query(CANDIDATES)
            .bind(name.site())
            .bind(baseline.name.inspection())
            .bind(name.inspection())
            .bind(t.max_distance_m)
            .fetch_all(&self.pool)
            .await
            .map_err(crate::Error::from)?;
        let mut candidates = Vec::with_capacity(rows.len());
        for row in &rows {
            let b: String = row.try_get("base_id").map_err(crate::Error::from)?;
            let c: String = row.try_get("cur_id").map_err(crate::Error::from)?;
            let distance_m: f64 = row.try_get("distance").map_err(crate::Error::from)?;
            if let (Some(&baseline), Some(&current)) = (bi.get(&b), ci.get(&c)) {
                candidates.push(Candidate { baseline, current, distance_m });
            }
        }
        let changes = match_defects(before, after, &candidates, t);
        Ok(InspectionChanges { inspection, baseline, thresholds: *t, changes })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_padded_boxes() {
        let a = ([0.0, 0.0, 0.0], [1.0, 1.0, 0.0]);
        assert!((padded_iou(&a, &a, 0.01) - 1.0).abs() < 1e-12);
        let far = ([5.0, 5.0, 0.0], [6.0, 6.0, 0.0]);
        assert_eq!(padded_iou(&a, &far, 0.01), 0.0);
        let half = ([0.5, 0.0, 0.0], [1.5, 1.0, 0.0]);
        let iou = padded_iou(&a, &half, 0.0);
        assert_eq!(iou, 0.0, "flat boxes without padding have no volume");
        let iou = padded_iou(&a, &half, 0.01);
        assert!(iou > 0.3 && iou < 0.36, "{iou}");
    }

    #[test]
    fn size_change_needs_tolerance_and_floor() {
        assert_eq!(size_change(1.0, 1.05, 0.1, 1e-4), None);
        assert_eq!(size_change(1.0, 1.2, 0.1, 1e-4), Some(Ordering::Greater));
        assert_eq!(size_change(1.0, 0.5, 0.1, 1e-4), Some(Ordering::Less));
        assert_eq!(size_change(0.0, 0.00005, 0.1, 1e-4), None);
    }
}
