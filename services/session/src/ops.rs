//! Annotation operations (stored through the map store, announced only after
//! the store acknowledged them) and robot control (thesis §4.5).

use sim_kit::names::AnnotationName;
use sim_kit::principal::Principal;
use sim_kit::service_error::ServiceError as _;
use sim_proto::v1 as pb;
use sim_proto::v1::annotation_event::Event;
use sim_proto::v1::join_response::Message as Out;
use tonic::Code;

use crate::bus::BusEvent;
use crate::connection::Joined;
use crate::frames;
use crate::hub::Hub;
use crate::outbox::Outbox;
use crate::validate::{self, AnnotationOp};
use crate::{Error, frames::into_pb};

/// What an operation needs of its connection.
#[derive(Debug)]
pub(crate) struct Ctx<'a> {
    pub hub: &'a Hub,
    pub principal: &'a Principal,
    pub outbox: &'a Outbox,
}

/// A version conflict on `name`: ABORTED with the version the map store
/// reports as stored (metadata `sim-current-version`).
fn conflict(name: &AnnotationName, e: Error) -> Error {
    match e.details().current_version {
        Some(current_version) => Error::Conflict { name: name.to_string(), current_version },
        None => e,
    }
}

/// Creates, updates or deletes an annotation sent in the sender's frame.
#[tracing::instrument(name = "session.annotation.op", skip_all, fields(op = %op.operation_id, participant = %j.id()))]
pub(crate) async fn annotation(cx: &Ctx<'_>, j: &Joined, op: pb::AnnotationOperation) -> Result<(), Error> {
    validate::free_id("annotation.operation_id", &op.operation_id)?;
    let (Some(to_ref), Some(from_ref)) = (j.frame.local_to_ref(), j.frame.ref_to_local()) else {
        return Err(Error::NotAligned { what: "annotations" });
    };
    let session = &j.session;
    let inspection = &session.info.inspection;
    let validated = validate::annotation_op(op.operation, j.frame.local(), inspection)?;
    let store = &cx.hub.store;
    let op_id = op.operation_id;
    // The acknowledgement is in the sender's frame: (T_{m_i}^{m_r})^{-1} X^{m_r}.
    let ack = |a: &pb::Annotation| {
        let annotation = Some(frames::annotation(a, from_ref));
        cx.outbox.reply(Out::AnnotationAck(pb::AnnotationAck { operation_id: op_id.clone(), annotation }));
    };
    let announce = |e: Event| {
        let msg = Out::Annotation(pb::AnnotationEvent { event: Some(e) });
        session.topic().map(|t| t.publish(BusEvent::new(j.id(), "", msg)))
    };
    match validated {
        AnnotationOp::Create { annotation, annotation_id } => {
            // Stored in m_r (X^{m_r} = T_{m_i}^{m_r} X^{m_i}); output-only fields are the store's.
            let a = pb::Annotation {
                name: String::new(),
                author: String::new(),
                create_time: None,
                update_time: None,
                version: 0,
                structure: String::new(),
                ..frames::annotation(&annotation, to_ref)
            };
            let req = pb::CreateAnnotationRequest {
                parent: inspection.to_string(),
                annotation: Some(a),
                annotation_id,
                request_id: op_id.clone(),
            };
            let stored = store.create_annotation(cx.principal, req).await?;
            ack(&stored);
            // A retried create returns the same version: announce it once.
            if !session.announced(&stored.name, stored.version) {
                announce(Event::Created(stored))?.await?;
            }
            Ok(())
        }
        AnnotationOp::Update { name, annotation, update_paths } => {
            let update_mask = (!update_paths.is_empty()).then_some(prost_types::FieldMask { paths: update_paths });
            let req =
                pb::UpdateAnnotationRequest { annotation: Some(frames::annotation(&annotation, to_ref)), update_mask };
            let stored = match store.update_annotation(cx.principal, req).await {
                Err(e) if e.is_store(Code::Aborted) => return Err(conflict(&name, e)),
                r => r?,
            };
            ack(&stored);
            if !session.announced(&stored.name, stored.version) {
                announce(Event::Updated(stored))?.await?;
            }
            Ok(())
        }
        AnnotationOp::Delete { name, version } => {
            let key = name.to_string();
            match store.delete_annotation(cx.principal, &name, version).await {
                Ok(()) => {}
                Err(e) if e.is_store(Code::Aborted) => return Err(conflict(&name, e)),
                // A retried delete whose first attempt went through.
                Err(e) if e.is_store(Code::NotFound) && session.deleted(&key) => {}
                Err(e) => return Err(e),
            }
            ack(&pb::Annotation { name: key.clone(), ..Default::default() });
            if !session.deleted(&key) {
                announce(Event::Deleted(key))?.await?;
            }
            Ok(())
        }
    }
}

/// A target pose Y^{m_i} from an MR/VR participant: Y^{m_r} = T_{m_i}^{m_r} Y^{m_i}
/// (projected to x, y, yaw for PLANAR_3, z up in m_r), delivered to the robot,
/// whose replica converts it into the robot's frame.
#[tracing::instrument(name = "session.robot.target", skip_all, fields(target = %t.target_id, robot = %t.robot))]
pub(crate) async fn robot_target(_cx: &Ctx<'_>, j: &Joined, t: pb::RobotTarget) -> Result<(), Error> {
    if !matches!(j.kind, pb::ParticipantKind::MrHeadset | pb::ParticipantKind::VrHeadset) {
        return Err(Error::NotAllowed { allowed: "MR and VR", action: "send robot targets" });
    }
    let t = validate::robot_target(t, j.frame.local())?;
    let to_ref = j.frame.local_to_ref().ok_or(Error::NotAligned { what: "robot targets" })?;
    let robot = j.session.participant(&t.robot).ok_or_else(|| Error::NoSuchParticipant(t.robot.clone()))?;
    if robot.kind != pb::ParticipantKind::Robot as i32 {
        return Err(Error::NotARobot(t.robot));
    }
    if !robot.aligned {
        return Err(Error::RobotNotAligned(t.robot));
    }
    let mut y = to_ref.compose(&t.pose)?;
    if t.dof == pb::RobotDof::Planar3 {
        y.iso = frames::planar(&y.iso);
    }
    let target =
        pb::RobotTarget { target_id: t.target_id, robot: t.robot.clone(), pose: Some(into_pb(y)), dof: t.dof as i32 };
    j.session.topic()?.publish(BusEvent::new(j.id(), &t.robot, Out::RobotTarget(target))).await?;
    Ok(())
}

/// A robot's progress, broadcast to everyone.
#[tracing::instrument(name = "session.robot.status", skip_all, fields(target = %s.target_id))]
pub(crate) async fn robot_status(_cx: &Ctx<'_>, j: &Joined, s: pb::RobotStatus) -> Result<(), Error> {
    if j.kind != pb::ParticipantKind::Robot {
        return Err(Error::NotAllowed { allowed: "robot", action: "report robot status" });
    }
    let s = validate::robot_status(s)?;
    j.session.topic()?.publish(BusEvent::new(j.id(), "", Out::RobotStatus(s))).await?;
    Ok(())
}
