//! The report a person reads: one self-contained HTML page for the
//! inspection's structure — the inspection, its element condition table, the
//! change since the previous inspection of the structure, a plan view (map
//! x/y, SVG) of the defects coloured by condition state, and the defect
//! table. Prints on one page for typical inspections; lists and plots at most
//! [`MAX_LISTED`] defects (and says how many more there are).

use std::fmt::Write as _;

use sim_store::annotations::{AnnotationGeometry, AnnotationRow};
use sim_store::compare::{ChangeKind, Thresholds};
use sim_store::history::quantity_unit;

use super::bcf::esc;
use super::{Ctx, Sink, WriteError, centre, defect_name};

/// Most defects listed and plotted.
pub(crate) const MAX_LISTED: usize = 2000;
/// Plan view size, px.
const W: f64 = 640.0;
const H: f64 = 400.0;

fn colour(cs: i32) -> &'static str {
    match cs {
        1 => "#2e7d32",
        2 => "#f9a825",
        3 => "#ef6c00",
        4 => "#c62828",
        _ => "#757575",
    }
}

fn kind_name(k: ChangeKind) -> &'static str {
    match k {
        ChangeKind::New => "new",
        ChangeKind::Grown => "grown",
        ChangeKind::Shrunk => "shrunk",
        ChangeKind::Unchanged => "unchanged",
        ChangeKind::NoLongerSeen => "no longer seen",
    }
}

/// The SVG plan view of `rows` (x right, y up).
fn plan(rows: &[AnnotationRow]) -> String {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for a in rows {
        if let Some(g) = &a.geometry {
            let (l, h) = sim_store::compare::extent(g);
            for k in 0..2 {
                lo[k] = lo[k].min(l[k]);
                hi[k] = hi[k].max(h[k]);
            }
        }
    }
    if !lo[0].is_finite() {
        return "<p>No defect has a position.</p>".into();
    }
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(0.5) * 1.1;
    let s = (W.min(H) - 20.0) / span;
    let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    let px = |x: f64, y: f64| (W / 2.0 + (x - cx) * s, H / 2.0 - (y - cy) * s);
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" viewBox=\"0 0 {W} {H}\" \
         role=\"img\" aria-label=\"plan view of the defects\"><rect width=\"{W}\" height=\"{H}\" fill=\"#fafafa\" stroke=\"#ccc\"/>"
    );
    for a in rows {
        let c = colour(a.condition_state);
        let title = format!("<title>{} {}</title>", esc(a.name.annotation()), defect_name(a.defect_type));
        match &a.geometry {
            Some(AnnotationGeometry::Boundary { exterior, .. }) => {
                let pts: Vec<String> =
                    exterior.iter().map(|p| px(p[0], p[1])).map(|(x, y)| format!("{x:.1},{y:.1}")).collect();
                let _ = write!(
                    svg,
                    "<polygon points=\"{}\" fill=\"{c}\" fill-opacity=\"0.5\" stroke=\"{c}\">{title}</polygon>",
                    pts.join(" ")
                );
            }
            Some(AnnotationGeometry::Box { min, max, .. }) => {
                let (x0, y0) = px(min[0], max[1]);
                let (x1, y1) = px(max[0], min[1]);
                let _ = write!(
                    svg,
                    "<rect x=\"{x0:.1}\" y=\"{y0:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"none\" stroke=\"{c}\">{title}</rect>",
                    (x1 - x0).max(1.0),
                    (y1 - y0).max(1.0)
                );
            }
            Some(AnnotationGeometry::Point(p)) => {
                let (x, y) = px(p[0], p[1]);
                let _ = write!(svg, "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"4\" fill=\"{c}\">{title}</circle>");
            }
            None => {}
        }
    }
    let bar = 1.0_f64.max((span / 5.0).round());
    let _ = write!(
        svg,
        "<line x1=\"10\" y1=\"{y:.1}\" x2=\"{x2:.1}\" y2=\"{y:.1}\" stroke=\"#000\"/><text x=\"10\" y=\"{ty:.1}\" \
         font-size=\"11\">{bar} m</text></svg>",
        y = H - 10.0,
        x2 = 10.0 + bar * s,
        ty = H - 14.0
    );
    svg
}

const STYLE: &str = "body{font-family:sans-serif;margin:1.5em;color:#222}table{border-collapse:collapse;margin:.5em 0}\
td,th{border:1px solid #ccc;padding:2px 6px;font-size:12px;text-align:left}th{background:#eee}\
h1{font-size:20px}h2{font-size:16px;margin-top:1.2em}.num{text-align:right}@media print{body{margin:0}}";

pub(super) async fn write(ctx: &Ctx, sink: &mut Sink) -> Result<(), WriteError> {
    let i = &ctx.inspection;
    let mut listed: Vec<AnnotationRow> = Vec::new();
    let mut total = 0usize;
    let mut pages = ctx.pages();
    while let Some(rows) = pages.next().await? {
        total += rows.len();
        let room = MAX_LISTED.saturating_sub(listed.len());
        listed.extend(rows.into_iter().take(room));
    }
    let mut h = String::new();
    let when = i.start_time.map(|t| t.format("%Y-%m-%d").to_string()).unwrap_or_else(|| "not recorded".into());
    let _ = write!(
        h,
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>Inspection report {name}</title>\
         <style>{STYLE}</style></head><body><h1>Inspection report: {structure}</h1>\
         <p>Inspection <b>{name}</b> {display} — started {when}; {total} defects.</p>",
        name = esc(&i.name.to_string()),
        structure = esc(&i.structure.to_string()),
        display = esc(&i.display_name),
    );
    h.push_str(
        "<h2>Element condition</h2><table><tr><th>element</th><th>defect</th><th>unit</th><th>count</th>\
        <th>CS1</th><th>CS2</th><th>CS3</th><th>CS4</th><th>not rated</th></tr>",
    );
    for r in ctx.store.condition_table(&i.name).await? {
        let s = &r.summary;
        let q = s.quantity_by_condition_state;
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{:.3}</td>\
             <td class=\"num\">{:.3}</td><td class=\"num\">{:.3}</td><td class=\"num\">{:.3}</td><td class=\"num\">{:.3}</td></tr>",
            esc(r.element.as_ref().map(|e| e.element()).unwrap_or("(none)")),
            defect_name(s.defect_type),
            quantity_unit(s.defect_type),
            s.count,
            q[0],
            q[1],
            q[2],
            q[3],
            s.unrated_quantity
        );
    }
    h.push_str("</table><h2>Change since the previous inspection</h2>");
    match ctx.store.previous_inspection(i).await? {
        None => h.push_str("<p>This is the first inspection of the structure.</p>"),
        Some(prev) => match ctx.store.compare_inspections(&i.name, Some(&prev.name), &Thresholds::default()).await {
            Ok(c) => {
                let _ = write!(
                    h,
                    "<p>Compared with <b>{}</b>: {} new, {} grown, {} shrunk, {} unchanged, {} no longer seen.</p>",
                    esc(&prev.name.to_string()),
                    c.count(ChangeKind::New),
                    c.count(ChangeKind::Grown),
                    c.count(ChangeKind::Shrunk),
                    c.count(ChangeKind::Unchanged),
                    c.count(ChangeKind::NoLongerSeen)
                );
                h.push_str(
                    "<table><tr><th>change</th><th>defect</th><th>element</th><th>area m² before → now</th>\
                    <th>length m</th><th>CS</th></tr>",
                );
                for d in c.changes.iter().filter(|d| d.kind != ChangeKind::Unchanged).take(MAX_LISTED) {
                    let a = d.either();
                    let (b, n) = (d.baseline.as_ref(), d.current.as_ref());
                    let f = |r: Option<&AnnotationRow>, v: fn(&AnnotationRow) -> f64| {
                        r.map(|r| format!("{:.3}", v(r))).unwrap_or("—".into())
                    };
                    let cs = |r: Option<&AnnotationRow>| r.map(|r| r.condition_state.to_string()).unwrap_or("—".into());
                    let _ = write!(
                        h,
                        "<tr><td>{}</td><td>{}</td><td>{}</td><td>{} → {}</td><td>{} → {}</td><td>{} → {}</td></tr>",
                        kind_name(d.kind),
                        defect_name(a.defect_type),
                        esc(a.element.as_ref().map(|e| e.element()).unwrap_or("")),
                        f(b, |r| r.area_m2),
                        f(n, |r| r.area_m2),
                        f(b, |r| r.length_m),
                        f(n, |r| r.length_m),
                        cs(b),
                        cs(n)
                    );
                }
                h.push_str("</table>");
            }
            Err(e) => {
                let _ = write!(h, "<p>No comparison: {}.</p>", esc(&e.to_string()));
            }
        },
    }
    h.push_str("<h2>Plan view (map frame, x right, y up)</h2>");
    h.push_str(&plan(&listed));
    h.push_str(
        "<h2>Defects</h2><table><tr><th>annotation</th><th>defect</th><th>element</th><th>CS</th>\
        <th>area m²</th><th>length m</th><th>max width mm</th><th>x, y, z</th><th>notes</th></tr>",
    );
    for a in &listed {
        let at = centre(a).map(|c| format!("{:.2}, {:.2}, {:.2}", c[0], c[1], c[2])).unwrap_or_default();
        let _ = write!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{:.3}</td>\
             <td class=\"num\">{:.3}</td><td class=\"num\">{:.2}</td><td>{at}</td><td>{}</td></tr>",
            esc(a.name.annotation()),
            defect_name(a.defect_type),
            esc(a.element.as_ref().map(|e| e.element()).unwrap_or("")),
            a.condition_state,
            a.area_m2,
            a.length_m,
            a.max_width_mm,
            esc(&a.notes)
        );
    }
    h.push_str("</table>");
    if total > listed.len() {
        let _ = write!(h, "<p>… and {} more defects (see the CSV export).</p>", total - listed.len());
    }
    h.push_str("</body></html>\n");
    sink.write(h.as_bytes()).await?;
    Ok(())
}
