//! Asset-manager reads: inspection changes, element history, exports.

use sim_kit::Principal;
use sim_kit::names::{ElementName, InspectionName};
use sim_proto::v1 as pb;
use sim_store::compare::Thresholds;

use super::{authorized, opt_in_site};
use crate::error::{Error, invalid};

/// A validated GetInspectionChanges.
#[derive(Debug)]
pub(crate) struct GetChanges {
    pub(crate) inspection: InspectionName,
    pub(crate) baseline: Option<InspectionName>,
    pub(crate) thresholds: Thresholds,
}

/// A validated DownloadInspectionExport.
#[derive(Debug)]
pub(crate) struct Export {
    pub(crate) inspection: InspectionName,
    pub(crate) format: pb::ExportFormat,
}

/// `v` if finite and in `[0, max]`; 0 means `default`.
fn threshold(field: &str, v: f64, max: f64, default: f64) -> Result<f64, Error> {
    if !(v.is_finite() && (0.0..=max).contains(&v)) {
        return invalid(format!("thresholds.{field}: must be a number in [0, {max}]"));
    }
    Ok(if v == 0.0 { default } else { v })
}

pub(crate) fn get_changes(p: &Principal, r: &pb::GetInspectionChangesRequest) -> Result<GetChanges, Error> {
    let inspection: InspectionName = authorized(p, "inspection", &r.inspection)?;
    let baseline = opt_in_site("baseline", &inspection, &r.baseline)?;
    let t = r.thresholds.unwrap_or_default();
    let d = Thresholds::default();
    let thresholds = Thresholds {
        max_distance_m: threshold("max_distance_m", t.max_distance_m, 100.0, d.max_distance_m)?,
        min_overlap: threshold("min_overlap", t.min_overlap, 1.0, d.min_overlap)?,
        size_tolerance: threshold("size_tolerance", t.size_tolerance, 10.0, d.size_tolerance)?,
    };
    Ok(GetChanges { inspection, baseline, thresholds })
}

pub(crate) fn get_history(p: &Principal, r: &pb::GetElementHistoryRequest) -> Result<ElementName, Error> {
    authorized(p, "element", &r.element)
}

pub(crate) fn export(p: &Principal, r: &pb::DownloadInspectionExportRequest) -> Result<Export, Error> {
    let inspection = authorized(p, "inspection", &r.inspection)?;
    match pb::ExportFormat::try_from(r.format) {
        Ok(pb::ExportFormat::Unspecified) => invalid("format: required"),
        Ok(format) => Ok(Export { inspection, format }),
        Err(_) => invalid(format!("format: unknown value {}", r.format)),
    }
}
