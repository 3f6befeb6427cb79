//! Validation of every client message, in the sender's own frame. Anything
//! rejected here becomes a `SessionError` with INVALID_ARGUMENT on the stream.

use sim_kit::convert::{self, ConvertError, Rigid};
use sim_kit::names;
use sim_proto::v1 as pb;

use crate::Error;

/// Longest free-form id (device id, operation id, target id) accepted.
pub const MAX_ID_LEN: usize = 128;

/// A validated hello.
#[derive(Debug, Clone)]
pub struct Hello {
    pub site: String,
    pub inspection_id: String,
    pub inspection: String,
    pub kind: pb::ParticipantKind,
    pub device_id: String,
    pub display_name: String,
    pub local_frame: String,
    pub alignment: Option<String>,
    pub resume_after_seq: u64,
}

/// A free-form id: non-empty, at most [`MAX_ID_LEN`] bytes, no control characters.
pub fn free_id(field: &str, v: &str) -> Result<(), Error> {
    if v.is_empty() || v.len() > MAX_ID_LEN || v.chars().any(char::is_control) {
        return Err(Error::invalid(format!("{field}: must be 1-{MAX_ID_LEN} characters without control characters")));
    }
    Ok(())
}

/// Validates a hello (the site check is the caller's).
pub fn hello(h: &pb::Hello) -> Result<Hello, Error> {
    let ids = names::parse("hello.inspection", &h.inspection, &["sites", "inspections"], false)?;
    let kind = convert::enum_value::<pb::ParticipantKind>("hello.kind", h.kind, false)?;
    free_id("hello.device_id", &h.device_id)?;
    free_id("hello.local_frame", &h.local_frame)?;
    if h.display_name.len() > 256 {
        return Err(Error::invalid("hello.display_name: at most 256 bytes"));
    }
    let alignment =
        if h.alignment.is_empty() { None } else { Some(alignment_name("hello.alignment", &h.alignment, ids[0])?) };
    Ok(Hello {
        site: ids[0].to_string(),
        inspection_id: ids[1].to_string(),
        inspection: h.inspection.clone(),
        kind,
        device_id: h.device_id.clone(),
        display_name: h.display_name.clone(),
        local_frame: h.local_frame.clone(),
        alignment,
        resume_after_seq: h.resume_after_seq,
    })
}

/// `sites/{site}/alignments/{a}` of the session's site.
pub fn alignment_name(field: &'static str, name: &str, site: &str) -> Result<String, Error> {
    let ids = names::parse(field, name, &["sites", "alignments"], false)?;
    if ids[0] != site {
        return Err(Error::invalid(format!("{field}: alignment {name:?} is not of site {site:?}")));
    }
    Ok(name.to_string())
}

/// An annotation name of this session's inspection.
pub fn annotation_name(field: &'static str, name: &str, inspection: &str) -> Result<(), Error> {
    names::parse(field, name, &["sites", "inspections", "annotations"], false)?;
    let parent = name.rsplitn(3, '/').nth(2).unwrap_or_default();
    if parent != inspection {
        return Err(Error::invalid(format!("{field}: {name:?} is not an annotation of {inspection}")));
    }
    Ok(())
}

/// A transform into the sender's frame: valid, and its `to_frame` is `local`.
pub fn rigid_in(field: &str, t: Option<&pb::RigidTransform>, local: &str) -> Result<Rigid, Error> {
    let r = convert::rigid(field, t)?;
    if r.to_frame != local {
        return Err(Error::invalid(format!(
            "{field}.to_frame: {:?} is not the participant's local frame {local:?}",
            r.to_frame
        )));
    }
    Ok(r)
}

/// Every transform of a pose sample is valid and in `local`; at least one is set.
pub fn pose(p: &pb::PoseSample, local: &str) -> Result<(), Error> {
    let parts = [
        ("pose.head", &p.head),
        ("pose.left_hand", &p.left_hand),
        ("pose.right_hand", &p.right_hand),
        ("pose.base", &p.base),
    ];
    let mut any = false;
    for (field, t) in parts {
        if let Some(t) = t {
            rigid_in(field, Some(t), local)?;
            any = true;
        }
    }
    if !any {
        return Err(Error::invalid("pose: at least one of head, left_hand, right_hand, base is required"));
    }
    Ok(())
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
pub fn geometry(a: &pb::Annotation, local: &str) -> Result<(), Error> {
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

/// A robot target sent in the sender's frame; returns its DOF and pose.
pub fn robot_target(t: &pb::RobotTarget, local: &str) -> Result<(pb::RobotDof, Rigid), Error> {
    free_id("robot_target.target_id", &t.target_id)?;
    free_id("robot_target.robot", &t.robot)?;
    let dof = convert::enum_value::<pb::RobotDof>("robot_target.dof", t.dof, false)?;
    let pose = rigid_in("robot_target.pose", t.pose.as_ref(), local)?;
    Ok((dof, pose))
}

/// A robot's progress report.
pub fn robot_status(s: &pb::RobotStatus) -> Result<(), Error> {
    free_id("robot_status.target_id", &s.target_id)?;
    convert::enum_value::<pb::RobotTargetState>("robot_status.state", s.state, false)?;
    if s.message.len() > 1024 {
        return Err(Error::invalid("robot_status.message: at most 1024 bytes"));
    }
    Ok(())
}
