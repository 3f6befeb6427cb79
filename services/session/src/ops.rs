//! Annotation operations (stored through the map store, announced only after
//! the store acknowledged them) and robot control (thesis §4.5).

use sim_kit::convert;
use sim_kit::names;
use sim_kit::principal::Principal;
use sim_proto::v1 as pb;
use sim_proto::v1::annotation_event::Event;
use sim_proto::v1::annotation_operation::Operation;
use sim_proto::v1::join_response::Message as Out;
use tonic::Code;

use crate::bus::BusEvent;
use crate::connection::Joined;
use crate::frames;
use crate::hub::Hub;
use crate::outbox::Outbox;
use crate::{Error, validate};

/// What an operation needs of its connection.
#[derive(Debug)]
pub struct Ctx<'a> {
    pub hub: &'a Hub,
    pub principal: &'a Principal,
    pub outbox: &'a Outbox,
}

impl Ctx<'_> {
    /// ABORTED with the stored version, read back from the store.
    async fn conflict(&self, name: &str) -> Error {
        match self.hub.store.get_annotation(self.principal, name).await {
            Ok(a) => Error::Conflict { name: name.to_string(), current_version: a.version },
            Err(e) => e,
        }
    }
}

fn is(e: &Error, code: Code) -> bool {
    matches!(e, Error::Store(s) if s.code() == code)
}

/// Creates, updates or deletes an annotation sent in the sender's frame.
#[tracing::instrument(name = "session.annotation.op", skip_all, fields(op = %op.operation_id, participant = %j.id()))]
pub async fn annotation(cx: &Ctx<'_>, j: &Joined, op: pb::AnnotationOperation) -> Result<(), Error> {
    validate::free_id("annotation.operation_id", &op.operation_id)?;
    let to_ref = j
        .frame
        .to_ref
        .ok_or_else(|| Error::FailedPrecondition("annotations need an alignment: send one first".into()))?;
    let from_ref = to_ref.inverse();
    let (session, local, rf) = (&j.session, j.frame.local.as_str(), j.session.ref_frame());
    let inspection = &session.info.inspection;
    let store = &cx.hub.store;
    let op_id = op.operation_id.clone();
    let ack = |a: &pb::Annotation| {
        let annotation = Some(frames::annotation(a, &from_ref, local));
        cx.outbox.reply(Out::AnnotationAck(pb::AnnotationAck { operation_id: op_id.clone(), annotation }));
    };
    let announce = |e: Event| {
        let msg = Out::Annotation(pb::AnnotationEvent { event: Some(e) });
        session.topic().map(|t| t.publish(BusEvent::new(j.id(), "", msg)))
    };
    match op.operation {
        None => Err(Error::invalid("annotation: one of create, update, delete is required")),
        Some(Operation::Create(c)) => {
            let a = c.annotation.ok_or_else(|| Error::invalid("annotation.create.annotation: missing"))?;
            validate::geometry(&a, local)?;
            if !c.annotation_id.is_empty() {
                names::check_id("annotation.create.annotation_id", &c.annotation_id)?;
            }
            // Output-only fields are the store's.
            let a = pb::Annotation {
                name: String::new(),
                author: String::new(),
                create_time: None,
                update_time: None,
                version: 0,
                structure: String::new(),
                ..frames::annotation(&a, &to_ref, rf)
            };
            let req = pb::CreateAnnotationRequest {
                parent: inspection.clone(),
                annotation: Some(a),
                annotation_id: c.annotation_id,
                request_id: op.operation_id.clone(),
            };
            let stored = store.create_annotation(cx.principal, req).await?;
            ack(&stored);
            // A retried create returns the same version: announce it once.
            if !session.announced(&stored.name, stored.version) {
                announce(Event::Created(stored))?.await?;
            }
            Ok(())
        }
        Some(Operation::Update(u)) => {
            let a = u.annotation.ok_or_else(|| Error::invalid("annotation.update.annotation: missing"))?;
            validate::annotation_name("annotation.update.annotation.name", &a.name, inspection)?;
            validate::geometry(&a, local)?;
            let name = a.name.clone();
            let update_mask = (!u.update_paths.is_empty()).then_some(prost_types::FieldMask { paths: u.update_paths });
            let req =
                pb::UpdateAnnotationRequest { annotation: Some(frames::annotation(&a, &to_ref, rf)), update_mask };
            let stored = match store.update_annotation(cx.principal, req).await {
                Err(e) if is(&e, Code::Aborted) => return Err(cx.conflict(&name).await),
                r => r?,
            };
            ack(&stored);
            if !session.announced(&stored.name, stored.version) {
                announce(Event::Updated(stored))?.await?;
            }
            Ok(())
        }
        Some(Operation::Delete(d)) => {
            validate::annotation_name("annotation.delete.name", &d.name, inspection)?;
            match store.delete_annotation(cx.principal, &d.name, d.version).await {
                Ok(()) => {}
                Err(e) if is(&e, Code::Aborted) => return Err(cx.conflict(&d.name).await),
                // A retried delete whose first attempt went through.
                Err(e) if is(&e, Code::NotFound) && session.deleted(&d.name) => {}
                Err(e) => return Err(e),
            }
            ack(&pb::Annotation { name: d.name.clone(), ..Default::default() });
            if !session.deleted(&d.name) {
                announce(Event::Deleted(d.name))?.await?;
            }
            Ok(())
        }
    }
}

/// A target pose Y^{m_i} from an MR/VR participant: Y^{m_r} = T_{m_i}^{m_r} Y^{m_i}
/// (projected to x, y, yaw for PLANAR_3, z up in m_r), delivered to the robot,
/// whose replica converts it into the robot's frame.
#[tracing::instrument(name = "session.robot.target", skip_all, fields(target = %t.target_id, robot = %t.robot))]
pub async fn robot_target(_cx: &Ctx<'_>, j: &Joined, t: pb::RobotTarget) -> Result<(), Error> {
    if !matches!(j.kind, pb::ParticipantKind::MrHeadset | pb::ParticipantKind::VrHeadset) {
        return Err(Error::PermissionDenied("only MR and VR participants may send robot targets".into()));
    }
    let (dof, pose) = validate::robot_target(&t, &j.frame.local)?;
    let to_ref = j
        .frame
        .to_ref
        .ok_or_else(|| Error::FailedPrecondition("robot targets need an alignment: send one first".into()))?;
    let robot = j
        .session
        .participant(&t.robot)
        .ok_or_else(|| Error::FailedPrecondition(format!("no participant {:?} in this session", t.robot)))?;
    if robot.kind != pb::ParticipantKind::Robot as i32 {
        return Err(Error::FailedPrecondition(format!("participant {:?} is not a robot", t.robot)));
    }
    if !robot.aligned {
        return Err(Error::FailedPrecondition(format!("robot {:?} has no alignment yet", t.robot)));
    }
    let mut y = to_ref * pose.iso;
    if dof == pb::RobotDof::Planar3 {
        y = frames::planar(&y);
    }
    let target = pb::RobotTarget {
        target_id: t.target_id,
        robot: t.robot.clone(),
        pose: Some(convert::rigid_to_pb(&pose.from_frame, j.session.ref_frame(), &y)),
        dof: dof as i32,
    };
    j.session.topic()?.publish(BusEvent::new(j.id(), &t.robot, Out::RobotTarget(target))).await?;
    Ok(())
}

/// A robot's progress, broadcast to everyone.
#[tracing::instrument(name = "session.robot.status", skip_all, fields(target = %s.target_id))]
pub async fn robot_status(_cx: &Ctx<'_>, j: &Joined, s: pb::RobotStatus) -> Result<(), Error> {
    if j.kind != pb::ParticipantKind::Robot {
        return Err(Error::PermissionDenied("only robot participants may report robot status".into()));
    }
    validate::robot_status(&s)?;
    j.session.topic()?.publish(BusEvent::new(j.id(), "", Out::RobotStatus(s))).await?;
    Ok(())
}
