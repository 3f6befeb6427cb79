//! BCF 3.0 (buildingSMART BIM Collaboration Format): a zip with
//! `bcf.version`, `extensions.xml`, `project.bcfp` and one folder per
//! annotation (its topic GUID) holding `markup.bcf` and `viewpoint.bcfv`.
//! The viewpoint is a perspective camera looking at the defect along its
//! surface normal (Newell's normal of the boundary; from above for points
//! and boxes), far enough back to frame it, in the map frame. Annotations
//! carry no image, so no snapshot is written. GUIDs are derived from the
//! annotation's name (SHA-256), so an export is the same for the same data.

use nalgebra::Vector3;
use sha2::{Digest, Sha256};
use sim_store::annotations::{AnnotationGeometry, AnnotationRow};

use super::zip::{ZipError, ZipWriter};
use super::{Ctx, Sink, WriteError, defect_name};
use crate::Error;

/// Vertical field of view of the viewpoint camera, degrees.
const FOV_DEG: f64 = 60.0;
const ASPECT: f64 = 4.0 / 3.0;

impl From<ZipError> for WriteError {
    fn from(e: ZipError) -> Self {
        match e {
            ZipError::Closed => WriteError::Closed,
            ZipError::TooLarge => WriteError::Failed(Error::Export("bcf zip over 4 GiB".into())),
        }
    }
}

/// XML text/attribute escaping.
pub(crate) fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // Characters XML 1.0 forbids.
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => {}
            c => out.push(c),
        }
    }
    out
}

/// A lower-case GUID from `tag` and `name` (RFC 4122 layout, version 8).
pub(crate) fn guid(tag: &str, name: &str) -> String {
    let h = Sha256::digest(format!("{tag}\n{name}").as_bytes());
    let mut b = [0u8; 16];
    b.copy_from_slice(&h[..16]);
    b[6] = (b[6] & 0x0f) | 0x80;
    b[8] = (b[8] & 0x3f) | 0x80;
    let x = hex::encode(b);
    format!("{}-{}-{}-{}-{}", &x[0..8], &x[8..12], &x[12..16], &x[16..20], &x[20..32])
}

/// Camera position, direction and up vector looking at `a`.
pub(crate) fn camera(a: &AnnotationRow) -> Option<([f64; 3], [f64; 3], [f64; 3])> {
    let g = a.geometry.as_ref()?;
    let (lo, hi) = sim_store::compare::extent(g);
    let c = Vector3::new((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0);
    let diag = (Vector3::from(hi) - Vector3::from(lo)).norm();
    let mut n = match g {
        AnnotationGeometry::Boundary { exterior, .. } => {
            // Newell's method.
            let mut n = Vector3::zeros();
            for (i, p) in exterior.iter().enumerate() {
                let q = exterior[(i + 1) % exterior.len()];
                n += Vector3::new(
                    (p[1] - q[1]) * (p[2] + q[2]),
                    (p[2] - q[2]) * (p[0] + q[0]),
                    (p[0] - q[0]) * (p[1] + q[1]),
                );
            }
            n
        }
        _ => Vector3::z(),
    };
    if n.norm() < 1e-12 {
        n = Vector3::z();
    }
    n = n.normalize();
    if n.z < 0.0 {
        n = -n;
    }
    let d = (diag / (FOV_DEG.to_radians() / 2.0).tan()).max(1.0);
    let eye = c + n * d;
    let dir = -n;
    let mut up = Vector3::z() - dir * dir.z;
    if up.norm() < 1e-6 {
        up = Vector3::y();
    }
    let up = up.normalize();
    Some(([eye.x, eye.y, eye.z], [dir.x, dir.y, dir.z], [up.x, up.y, up.z]))
}

fn xyz(tag: &str, v: [f64; 3]) -> String {
    format!("<{tag}><X>{}</X><Y>{}</Y><Z>{}</Z></{tag}>", v[0], v[1], v[2])
}

/// The viewpoint file of `a` with GUID `vp`.
pub(crate) fn viewpoint(a: &AnnotationRow, vp: &str) -> Option<String> {
    let (eye, dir, up) = camera(a)?;
    Some(format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<VisualizationInfo Guid=\"{vp}\"><PerspectiveCamera>{}{}{}\
         <FieldOfView>{FOV_DEG}</FieldOfView><AspectRatio>{ASPECT}</AspectRatio></PerspectiveCamera></VisualizationInfo>\n",
        xyz("CameraViewPoint", eye),
        xyz("CameraDirection", dir),
        xyz("CameraUpVector", up)
    ))
}

fn title(a: &AnnotationRow) -> String {
    let on = a.element.as_ref().map(|e| format!(" on {}", e.element())).unwrap_or_default();
    let cs = if a.condition_state > 0 { format!(" (CS {})", a.condition_state) } else { String::new() };
    format!("{}{on}{cs}", defect_name(a.defect_type))
}

fn description(a: &AnnotationRow) -> String {
    let mut d = format!(
        "{}; area {} m2, length {} m, max width {} mm, condition state {}",
        a.name, a.area_m2, a.length_m, a.max_width_mm, a.condition_state
    );
    if !a.notes.is_empty() {
        d.push_str("; ");
        d.push_str(&a.notes);
    }
    d
}

/// The markup file of `a` (topic `topic`, viewpoint `vp` if it has one).
pub(crate) fn markup(a: &AnnotationRow, topic: &str, vp: Option<&str>) -> String {
    let viewpoints = vp
        .map(|vp| {
            format!(
                "<Viewpoints><ViewPoint Guid=\"{vp}\"><Viewpoint>viewpoint.bcfv</Viewpoint></ViewPoint></Viewpoints>"
            )
        })
        .unwrap_or_default();
    let author = if a.author.is_empty() { "sim" } else { &a.author };
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<Markup><Topic Guid=\"{topic}\" TopicType=\"Defect\" \
         TopicStatus=\"Open\"><Title>{}</Title><Labels><Label>{}</Label></Labels>\
         <CreationDate>{}</CreationDate><CreationAuthor>{}</CreationAuthor><ModifiedDate>{}</ModifiedDate>\
         <Description>{}</Description>{viewpoints}</Topic></Markup>\n",
        esc(&title(a)),
        defect_name(a.defect_type),
        a.create_time.to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
        esc(author),
        a.update_time.to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
        esc(&description(a)),
    )
}

const LABELS: [&str; 9] = [
    "unspecified",
    "crack",
    "spalling",
    "corrosion",
    "efflorescence",
    "delamination",
    "exposed-rebar",
    "scaling",
    "other",
];

fn extensions() -> String {
    let labels: String = LABELS.iter().map(|l| format!("<TopicLabel>{l}</TopicLabel>")).collect();
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<Extensions><TopicTypes><TopicType>Defect</TopicType></TopicTypes>\
         <TopicStatuses><TopicStatus>Open</TopicStatus></TopicStatuses><TopicLabels>{labels}</TopicLabels></Extensions>\n"
    )
}

pub(super) async fn write(ctx: &Ctx, sink: &mut Sink) -> Result<(), WriteError> {
    let mut zip = ZipWriter::new(sink);
    let version = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<Version VersionId=\"3.0\"/>\n";
    zip.entry(sink, "bcf.version", version.as_bytes()).await?;
    zip.entry(sink, "extensions.xml", extensions().as_bytes()).await?;
    let project = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<ProjectInfo><Project ProjectId=\"{}\"><Name>{}</Name></Project></ProjectInfo>\n",
        guid("project", &ctx.inspection.name.to_string()),
        esc(&format!("{} ({})", ctx.inspection.name, ctx.inspection.structure))
    );
    zip.entry(sink, "project.bcfp", project.as_bytes()).await?;
    let mut pages = ctx.pages();
    while let Some(rows) = pages.next().await? {
        for a in &rows {
            let name = a.name.to_string();
            let topic = guid("topic", &name);
            let vp_guid = guid("viewpoint", &name);
            let vp = viewpoint(a, &vp_guid);
            let m = markup(a, &topic, vp.as_ref().map(|_| vp_guid.as_str()));
            zip.entry(sink, &format!("{topic}/markup.bcf"), m.as_bytes()).await?;
            if let Some(vp) = vp {
                zip.entry(sink, &format!("{topic}/viewpoint.bcfv"), vp.as_bytes()).await?;
            }
        }
    }
    zip.finish(sink).await?;
    Ok(())
}
