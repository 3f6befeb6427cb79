//! GeoJSON (RFC 7946): one Feature per annotation. Coordinates are WGS 84
//! `[longitude, latitude, height]` when the map is georeferenced; otherwise
//! they stay in the map frame and the collection says so in a foreign
//! member `"frame"` (a GIS will not place them). Boxes become the polygon of
//! their footprint at their lowest height, with the exact box in the
//! properties; annotations without geometry have `"geometry": null`.

use serde_json::{Value, json};
use sim_store::annotations::{AnnotationGeometry, AnnotationRow};

use super::{Ctx, Sink, WriteError, defect_name};

fn coord(ctx: &Ctx, p: [f64; 3]) -> Value {
    let c = match &ctx.georef {
        Some(g) => g.to_wgs84(p),
        None => p,
    };
    json!(c)
}

/// A closed ring (RFC 7946 repeats the first position).
fn ring(ctx: &Ctx, points: &[[f64; 3]]) -> Value {
    let mut out: Vec<Value> = points.iter().map(|p| coord(ctx, *p)).collect();
    if let Some(first) = out.first().cloned() {
        out.push(first);
    }
    Value::Array(out)
}

fn geometry(ctx: &Ctx, g: Option<&AnnotationGeometry>) -> Value {
    match g {
        None => Value::Null,
        Some(AnnotationGeometry::Point(p)) => json!({"type": "Point", "coordinates": coord(ctx, *p)}),
        Some(AnnotationGeometry::Boundary { exterior, holes, .. }) => {
            let mut rings = vec![ring(ctx, exterior)];
            rings.extend(holes.iter().map(|h| ring(ctx, h)));
            json!({"type": "Polygon", "coordinates": rings})
        }
        Some(AnnotationGeometry::Box { min, max, .. }) => {
            let z = min[2];
            let foot = [[min[0], min[1], z], [max[0], min[1], z], [max[0], max[1], z], [min[0], max[1], z]];
            json!({"type": "Polygon", "coordinates": [ring(ctx, &foot)]})
        }
    }
}

fn feature(ctx: &Ctx, a: &AnnotationRow) -> Value {
    let mut props = json!({
        "inspection": a.name.inspection_name().to_string(),
        "structure": a.structure.to_string(),
        "element": a.element.as_ref().map(|e| e.to_string()),
        "defect_type": defect_name(a.defect_type),
        "condition_state": a.condition_state,
        "area_m2": a.area_m2,
        "length_m": a.length_m,
        "max_width_mm": a.max_width_mm,
        "notes": a.notes,
        "author": a.author,
        "create_time": a.create_time.to_rfc3339(),
    });
    if let Some(AnnotationGeometry::Box { min, max, .. }) = &a.geometry {
        props["box_min"] = json!(min);
        props["box_max"] = json!(max);
    }
    json!({"type": "Feature", "id": a.name.to_string(), "geometry": geometry(ctx, a.geometry.as_ref()), "properties": props})
}

pub(super) async fn write(ctx: &Ctx, sink: &mut Sink) -> Result<(), WriteError> {
    let mut head = json!({"type": "FeatureCollection", "name": ctx.inspection.name.to_string()});
    if ctx.georef.is_none() {
        head["frame"] = json!(ctx.frame.clone().unwrap_or_default());
    }
    // The head without its closing brace, then the features, then "]}".
    let head = serde_json::to_string(&head).map_err(|e| WriteError::Failed(crate::Error::Export(e.to_string())))?;
    sink.write(head.trim_end_matches('}').as_bytes()).await?;
    sink.write(b",\"features\":[").await?;
    let mut first = true;
    let mut pages = ctx.pages();
    while let Some(rows) = pages.next().await? {
        for a in &rows {
            if !first {
                sink.write(b",\n").await?;
            }
            first = false;
            let f = serde_json::to_vec(&feature(ctx, a))
                .map_err(|e| WriteError::Failed(crate::Error::Export(e.to_string())))?;
            sink.write(&f).await?;
        }
    }
    sink.write(b"]}\n").await?;
    Ok(())
}
