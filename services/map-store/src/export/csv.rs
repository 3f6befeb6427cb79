//! CSV (RFC 4180, CRLF line ends): one row per defect, and the element
//! condition table in the style of AASHTO / OSIM element inspection
//! (element, defect, unit, quantity in condition states 1-4). Text cells
//! that a spreadsheet would run as a formula (`= + - @`, tab, CR) get a
//! leading `'`.

use sim_store::annotations::{AnnotationGeometry, AnnotationRow};
use sim_store::history::quantity_unit;

use super::{Ctx, Sink, WriteError, centre, defect_name};

/// A text cell, quoted when needed and defused against formula injection.
pub(crate) fn cell(s: &str) -> String {
    let s = if s.starts_with(['=', '+', '-', '@', '\t', '\r']) { format!("'{s}") } else { s.to_string() };
    if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s }
}

fn num(v: f64) -> String {
    format!("{v}")
}

fn geometry_kind(a: &AnnotationRow) -> &'static str {
    match &a.geometry {
        None => "",
        Some(AnnotationGeometry::Point(_)) => "point",
        Some(AnnotationGeometry::Boundary { .. }) => "boundary",
        Some(AnnotationGeometry::Box { .. }) => "box",
    }
}

const DEFECT_HEADER: &str = "annotation,inspection,structure,element,defect_type,condition_state,area_m2,length_m,\
max_width_mm,geometry,x,y,z,notes,author,create_time\r\n";

fn defect_row(a: &AnnotationRow) -> String {
    let c = centre(a);
    let xyz = |k: usize| c.map(|c| num(c[k])).unwrap_or_default();
    let cells = [
        cell(&a.name.to_string()),
        cell(&a.name.inspection_name().to_string()),
        cell(&a.structure.to_string()),
        cell(&a.element.as_ref().map(|e| e.to_string()).unwrap_or_default()),
        defect_name(a.defect_type).to_string(),
        a.condition_state.to_string(),
        num(a.area_m2),
        num(a.length_m),
        num(a.max_width_mm),
        geometry_kind(a).to_string(),
        xyz(0),
        xyz(1),
        xyz(2),
        cell(&a.notes),
        cell(&a.author),
        a.create_time.to_rfc3339(),
    ];
    let mut line = cells.join(",");
    line.push_str("\r\n");
    line
}

pub(super) async fn defects(ctx: &Ctx, sink: &mut Sink) -> Result<(), WriteError> {
    sink.write(DEFECT_HEADER.as_bytes()).await?;
    let mut pages = ctx.pages();
    while let Some(rows) = pages.next().await? {
        let mut out = String::new();
        for a in &rows {
            out.push_str(&defect_row(a));
        }
        sink.write(out.as_bytes()).await?;
    }
    Ok(())
}

pub(super) async fn condition(ctx: &Ctx, sink: &mut Sink) -> Result<(), WriteError> {
    sink.write(b"element,defect_type,unit,count,cs1,cs2,cs3,cs4,unrated,total_quantity,worst_condition_state\r\n")
        .await?;
    for r in ctx.store.condition_table(&ctx.inspection.name).await? {
        let s = &r.summary;
        let q = s.quantity_by_condition_state;
        let total = q.iter().sum::<f64>() + s.unrated_quantity;
        let cells = [
            cell(&r.element.as_ref().map(|e| e.to_string()).unwrap_or_default()),
            defect_name(s.defect_type).to_string(),
            quantity_unit(s.defect_type).to_string(),
            s.count.to_string(),
            num(q[0]),
            num(q[1]),
            num(q[2]),
            num(q[3]),
            num(s.unrated_quantity),
            num(total),
            s.worst_condition_state.to_string(),
        ];
        sink.write(format!("{}\r\n", cells.join(",")).as_bytes()).await?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::cell;

    #[test]
    fn cells_are_quoted_and_defused() {
        assert_eq!(cell("plain"), "plain");
        assert_eq!(cell("a,b"), "\"a,b\"");
        assert_eq!(cell("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(cell("=HYPERLINK(1)"), "'=HYPERLINK(1)");
        assert_eq!(cell("line\nbreak"), "\"line\nbreak\"");
    }
}
