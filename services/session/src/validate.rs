//! Validation of every client message and request, in the sender's own frame.
//! Each function returns the typed, validated message that the handlers then
//! use (names parsed, transforms converted); anything rejected here becomes
//! INVALID_ARGUMENT (on the stream, a `SessionError`).

use sim_geometry::NamedTransform;
use sim_kit::convert::{self, ConvertError};
use sim_kit::names::{self, AlignmentName, AnnotationName, InSite as _, InspectionName, PanoramaName, SiteName};
use sim_proto::v1 as pb;
use sim_proto::v1::annotation_operation::Operation;

use crate::Error;
use crate::frames::Pose;

/// Longest free-form id (device id, operation id, target id) accepted.
const MAX_ID_LEN: usize = 128;

/// Most names in one `NotifySiteChange`.
const MAX_NAMES: usize = 256;

/// A validated hello.
#[derive(Debug, Clone)]
pub(crate) struct Hello {
    pub inspection: InspectionName,
    pub kind: pb::ParticipantKind,
    pub device_id: String,
    pub display_name: String,
    pub local_frame: String,
    pub alignment: Option<AlignmentName>,
    pub resume_after_seq: u64,
}

/// A free-form id: non-empty, at most [`MAX_ID_LEN`] bytes, no control characters.
pub(crate) fn free_id(field: &str, v: &str) -> Result<(), Error> {
    if v.is_empty() || v.len() > MAX_ID_LEN || v.chars().any(char::is_control) {
        return Err(Error::invalid(format!("{field}: must be 1-{MAX_ID_LEN} characters without control characters")));
    }
    Ok(())
}

/// Validates a hello (the site check is the caller's).
pub(crate) fn hello(h: pb::Hello) -> Result<Hello, Error> {
    let inspection = InspectionName::parse("hello.inspection", &h.inspection)?;
    let kind = convert::enum_value::<pb::ParticipantKind>("hello.kind", h.kind, false)?;
    free_id("hello.device_id", &h.device_id)?;
    free_id("hello.local_frame", &h.local_frame)?;
    if h.display_name.len() > 256 {
        return Err(Error::invalid("hello.display_name: at most 256 bytes"));
    }
    let alignment = if h.alignment.is_empty() {
        None
    } else {
        Some(alignment_name("hello.alignment", &h.alignment, inspection.site())?)
    };
    Ok(Hello {
        inspection,
        kind,
        device_id: h.device_id,
        display_name: h.display_name,
        local_frame: h.local_frame,
        alignment,
        resume_after_seq: h.resume_after_seq,
    })
}

/// `sites/{site}/alignments/{a}` of the session's site.
pub(crate) fn alignment_name(field: &'static str, name: &str, site: &str) -> Result<AlignmentName, Error> {
    let a = AlignmentName::parse(field, name)?;
    if a.site() != site {
        return Err(Error::invalid(format!("{field}: alignment {name:?} is not of site {site:?}")));
    }
    Ok(a)
}

/// An annotation name of this session's inspection.
fn annotation_name(field: &'static str, name: &str, inspection: &InspectionName) -> Result<AnnotationName, Error> {
    let a = AnnotationName::parse(field, name)?;
    if a.inspection_name() != *inspection {
        return Err(Error::invalid(format!("{field}: {name:?} is not an annotation of {inspection}")));
    }
    Ok(a)
}

/// A transform into the sender's frame: valid, and its `to_frame` is `local`.
fn rigid_in(field: &str, t: Option<&pb::RigidTransform>, local: &str) -> Result<NamedTransform, Error> {
    let r = convert::rigid(field, t)?;
    // Copied to other participants: bounded (issue 13, finding 7).
    free_id(&format!("{field}.from_frame"), &r.from_frame)?;
    if r.to_frame != local {
        return Err(Error::invalid(format!(
            "{field}.to_frame: {:?} is not the participant's local frame {local:?}",
            r.to_frame
        )));
    }
    Ok(r)
}

/// A pose sample: every transform valid and in `local`, at least one set.
pub(crate) fn pose(p: &pb::PoseSample, local: &str) -> Result<Pose, Error> {
    let pose = Pose::parse(p)?;
    let mut any = false;
    for (field, t) in pose.parts() {
        // Copied to every receiver: bounded (issue 13, finding 7).
        free_id(&format!("{field}.from_frame"), &t.from_frame)?;
        if t.to_frame != local {
            return Err(Error::invalid(format!(
                "{field}.to_frame: {:?} is not the participant's local frame {local:?}",
                t.to_frame
            )));
        }
        any = true;
    }
    if !any {
        return Err(Error::invalid("pose: at least one of head, left_hand, right_hand, base is required"));
    }
    Ok(pose)
}

fn frame_name(field: &str, frame: &str, local: &str) -> Result<(), Error> {
    if frame.is_empty() || frame == local {
        Ok(())
    } else {
        Err(Error::invalid(format!("{field}: frame {frame:?} is not the participant's local frame {local:?}")))
    }
}

/// The geometry of an annotation sent in the sender's frame (absent is fine
/// for updates that do not touch it).
fn geometry(a: &pb::Annotation, local: &str) -> Result<(), Error> {
    use pb::annotation::Geometry;
    match &a.geometry {
        None => {}
        Some(Geometry::Point(p)) => {
            convert::point3("annotation.point", Some(p))?;
        }
        Some(Geometry::Boundary(poly)) => {
            frame_name("annotation.boundary.frame", &poly.frame, local)?;
            convert::ring3("annotation.boundary.exterior", poly.exterior.as_ref())?;
            for (i, h) in poly.holes.iter().enumerate() {
                convert::ring3(&format!("annotation.boundary.holes[{i}]"), Some(h))?;
            }
        }
        Some(Geometry::Box(b)) => {
            frame_name("annotation.box.frame", &b.frame, local)?;
            let lo = convert::point3("annotation.box.min", b.min.as_ref())?;
            let hi = convert::point3("annotation.box.max", b.max.as_ref())?;
            if lo.x > hi.x || lo.y > hi.y || lo.z > hi.z {
                return Err(ConvertError::Invalid {
                    field: "annotation.box".into(),
                    message: "min exceeds max".into(),
                }
                .into());
            }
        }
    }
    for (field, v) in [
        ("annotation.area_m2", a.area_m2),
        ("annotation.length_m", a.length_m),
        ("annotation.max_width_mm", a.max_width_mm),
    ] {
        if !v.is_finite() {
            return Err(ConvertError::NotFinite { field: field.into() }.into());
        }
    }
    convert::enum_value::<pb::DefectType>("annotation.defect_type", a.defect_type, true)?;
    Ok(())
}

/// A validated annotation operation; geometry still in the sender's frame.
#[derive(Debug, Clone)]
pub(crate) enum AnnotationOp {
    Create { annotation: pb::Annotation, annotation_id: String },
    Update { name: AnnotationName, annotation: pb::Annotation, update_paths: Vec<String> },
    Delete { name: AnnotationName, version: i64 },
}

/// An annotation operation of the session's `inspection`, sent in `local`.
pub(crate) fn annotation_op(
    op: Option<Operation>,
    local: &str,
    inspection: &InspectionName,
) -> Result<AnnotationOp, Error> {
    match op {
        None => Err(Error::invalid("annotation: one of create, update, delete is required")),
        Some(Operation::Create(c)) => {
            let a = c.annotation.ok_or_else(|| Error::invalid("annotation.create.annotation: missing"))?;
            geometry(&a, local)?;
            if !c.annotation_id.is_empty() {
                names::check_id("annotation.create.annotation_id", &c.annotation_id)?;
            }
            Ok(AnnotationOp::Create { annotation: a, annotation_id: c.annotation_id })
        }
        Some(Operation::Update(u)) => {
            let a = u.annotation.ok_or_else(|| Error::invalid("annotation.update.annotation: missing"))?;
            let name = annotation_name("annotation.update.annotation.name", &a.name, inspection)?;
            geometry(&a, local)?;
            Ok(AnnotationOp::Update { name, annotation: a, update_paths: u.update_paths })
        }
        Some(Operation::Delete(d)) => {
            let name = annotation_name("annotation.delete.name", &d.name, inspection)?;
            Ok(AnnotationOp::Delete { name, version: d.version })
        }
    }
}

/// A validated robot target, its pose T_{target}^{m_i} in the sender's frame.
#[derive(Debug, Clone)]
pub(crate) struct RobotTarget {
    pub target_id: String,
    pub robot: String,
    pub dof: pb::RobotDof,
    pub pose: NamedTransform,
}

/// A robot target sent in the sender's frame `local`.
pub(crate) fn robot_target(t: pb::RobotTarget, local: &str) -> Result<RobotTarget, Error> {
    free_id("robot_target.target_id", &t.target_id)?;
    free_id("robot_target.robot", &t.robot)?;
    let dof = convert::enum_value::<pb::RobotDof>("robot_target.dof", t.dof, false)?;
    let pose = rigid_in("robot_target.pose", t.pose.as_ref(), local)?;
    Ok(RobotTarget { target_id: t.target_id, robot: t.robot, dof, pose })
}

/// A robot's progress report.
pub(crate) fn robot_status(s: pb::RobotStatus) -> Result<pb::RobotStatus, Error> {
    free_id("robot_status.target_id", &s.target_id)?;
    convert::enum_value::<pb::RobotTargetState>("robot_status.state", s.state, false)?;
    if s.message.len() > 1024 {
        return Err(Error::invalid("robot_status.message: at most 1024 bytes"));
    }
    Ok(s)
}

/// One superseded alignment of a site change.
#[derive(Debug, Clone)]
pub(crate) struct Superseded {
    pub old: AlignmentName,
    pub new: AlignmentName,
}

impl Superseded {
    pub(crate) fn to_pb(&self) -> pb::AlignmentSuperseded {
        pb::AlignmentSuperseded { old_alignment: self.old.to_string(), new_alignment: self.new.to_string() }
    }
}

/// A validated `NotifySiteChange`: every name of the site.
#[derive(Debug, Clone)]
pub(crate) struct SiteChange {
    pub site: SiteName,
    pub panoramas: Vec<PanoramaName>,
    pub superseded: Vec<Superseded>,
}

/// Validates a `NotifySiteChange` (the caller's rights are the handler's).
pub(crate) fn site_change(req: &pb::NotifySiteChangeRequest) -> Result<SiteChange, Error> {
    let site = SiteName::parse("site", &req.site)?;
    if req.panoramas.len() + req.superseded_alignments.len() > MAX_NAMES {
        return Err(Error::invalid(format!("at most {MAX_NAMES} panoramas and superseded alignments per request")));
    }
    let mut panoramas = Vec::with_capacity(req.panoramas.len());
    for name in &req.panoramas {
        let p = PanoramaName::parse("panoramas", name)?;
        if p.site_id() != site.site() {
            return Err(Error::invalid(format!("panoramas: {name:?} is not of site {:?}", site.site())));
        }
        panoramas.push(p);
    }
    let superseded = req
        .superseded_alignments
        .iter()
        .map(|s| {
            Ok(Superseded {
                old: alignment_name("superseded_alignments.old_alignment", &s.old_alignment, site.site())?,
                new: alignment_name("superseded_alignments.new_alignment", &s.new_alignment, site.site())?,
            })
        })
        .collect::<Result<_, Error>>()?;
    Ok(SiteChange { site, panoramas, superseded })
}
