//! GetInspectionChanges and GetElementHistory: the comparison and the
//! summaries from [`sim_store::compare`] / [`sim_store::history`] as messages.

use sim_proto::v1 as pb;
use sim_store::annotations::AnnotationRow;
use sim_store::compare::{ChangeKind, InspectionChanges};
use sim_store::history::{DefectSummary, ElementInspection};
use tonic::Request;
use tracing::instrument;

use crate::Svc;
use crate::error::Error;
use crate::validate::compare as vc;
use crate::wire::ts;

fn kind(k: ChangeKind) -> pb::ChangeKind {
    match k {
        ChangeKind::New => pb::ChangeKind::New,
        ChangeKind::Grown => pb::ChangeKind::Grown,
        ChangeKind::Shrunk => pb::ChangeKind::Shrunk,
        ChangeKind::Unchanged => pb::ChangeKind::Unchanged,
        ChangeKind::NoLongerSeen => pb::ChangeKind::NoLongerSeen,
    }
}

fn sizes(a: Option<&AnnotationRow>) -> pb::DefectSizes {
    a.map_or_else(pb::DefectSizes::default, |a| pb::DefectSizes {
        area_m2: a.area_m2,
        length_m: a.length_m,
        max_width_mm: a.max_width_mm,
        condition_state: a.condition_state,
    })
}

fn count(n: usize) -> i32 {
    i32::try_from(n).unwrap_or(i32::MAX)
}

/// The comparison as its message.
pub(crate) fn changes_pb(c: &InspectionChanges) -> pb::InspectionChanges {
    let changes = c
        .changes
        .iter()
        .map(|d| {
            let (b, a) = (sizes(d.baseline.as_ref()), sizes(d.current.as_ref()));
            let one = d.either();
            pb::DefectChange {
                kind: kind(d.kind) as i32,
                baseline_annotation: d.baseline.as_ref().map(|r| r.name.to_string()).unwrap_or_default(),
                annotation: d.current.as_ref().map(|r| r.name.to_string()).unwrap_or_default(),
                defect_type: one.defect_type,
                element: one.element.as_ref().map(|e| e.to_string()).unwrap_or_default(),
                area_delta_m2: a.area_m2 - b.area_m2,
                length_delta_m: a.length_m - b.length_m,
                max_width_delta_mm: a.max_width_mm - b.max_width_mm,
                condition_state_delta: a.condition_state - b.condition_state,
                baseline: Some(b),
                current: Some(a),
                distance_m: d.distance_m,
                overlap: d.overlap,
            }
        })
        .collect();
    pb::InspectionChanges {
        inspection: c.inspection.name.to_string(),
        baseline: c.baseline.name.to_string(),
        structure: c.inspection.structure.to_string(),
        thresholds: Some(pb::ChangeThresholds {
            max_distance_m: c.thresholds.max_distance_m,
            min_overlap: c.thresholds.min_overlap,
            size_tolerance: c.thresholds.size_tolerance,
        }),
        changes,
        new_count: count(c.count(ChangeKind::New)),
        grown_count: count(c.count(ChangeKind::Grown)),
        shrunk_count: count(c.count(ChangeKind::Shrunk)),
        unchanged_count: count(c.count(ChangeKind::Unchanged)),
        no_longer_seen_count: count(c.count(ChangeKind::NoLongerSeen)),
    }
}

fn defect_pb(d: &DefectSummary) -> pb::ElementDefectSummary {
    pb::ElementDefectSummary {
        defect_type: d.defect_type,
        count: i32::try_from(d.count).unwrap_or(i32::MAX),
        worst_condition_state: d.worst_condition_state,
        quantity_by_condition_state: d.quantity_by_condition_state.to_vec(),
        total_area_m2: d.total_area_m2,
        total_length_m: d.total_length_m,
        max_width_mm: d.max_width_mm,
    }
}

fn inspection_pb(i: &ElementInspection) -> pb::ElementInspectionSummary {
    let sum = |f: fn(&DefectSummary) -> f64| i.defects.iter().map(f).sum::<f64>();
    pb::ElementInspectionSummary {
        inspection: i.inspection.to_string(),
        display_name: i.display_name.clone(),
        start_time: i.start_time.and_then(ts),
        defect_count: i32::try_from(i.defects.iter().map(|d| d.count).sum::<i64>()).unwrap_or(i32::MAX),
        worst_condition_state: i.defects.iter().map(|d| d.worst_condition_state).max().unwrap_or(0),
        total_area_m2: sum(|d| d.total_area_m2),
        total_length_m: sum(|d| d.total_length_m),
        max_width_mm: i.defects.iter().map(|d| d.max_width_mm).fold(0.0, f64::max),
        defects: i.defects.iter().map(defect_pb).collect(),
    }
}

impl Svc {
    #[instrument(name = "map_store.inspection.changes", skip_all, fields(inspection = %r.get_ref().inspection))]
    pub(crate) async fn get_inspection_changes(
        &self,
        r: Request<pb::GetInspectionChangesRequest>,
    ) -> Result<pb::InspectionChanges, Error> {
        let v = vc::get_changes(&self.caller(&r)?, r.get_ref())?;
        let c = self.store.compare_inspections(&v.inspection, v.baseline.as_ref(), &v.thresholds).await?;
        tracing::info!(changes = c.changes.len(), baseline = %c.baseline.name, "compared");
        Ok(changes_pb(&c))
    }

    #[instrument(name = "map_store.element.history", skip_all, fields(element = %r.get_ref().element))]
    pub(crate) async fn get_element_history(
        &self,
        r: Request<pb::GetElementHistoryRequest>,
    ) -> Result<pb::ElementHistory, Error> {
        let element = vc::get_history(&self.caller(&r)?, r.get_ref())?;
        let history = self.store.element_history(&element).await?;
        Ok(pb::ElementHistory {
            element: element.to_string(),
            inspections: history.iter().map(inspection_pb).collect(),
        })
    }
}
