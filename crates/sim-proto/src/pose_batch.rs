//! `sim.v1.PoseBatch`, written by hand instead of generated (prost-build
//! `extern_path`, see `build.rs`) so a server can encode each pose **once** and
//! send the same bytes to every receiver that sees it in the same frame.
//!
//! On the wire it is exactly the generated message (`repeated ParticipantPose
//! poses = 1;`): a length-delimited field 1 per pose. Entries of
//! [`PoseBatch::encoded`] are written first, then those of
//! [`PoseBatch::poses`]; decoding fills only `poses`, so clients read poses
//! as with any generated message.

use std::fmt;

use prost::bytes::{Buf, BufMut, Bytes};
use prost::encoding::{self, DecodeContext, WireType};
use prost::{DecodeError, Message};

use crate::v1::ParticipantPose;

/// Latest poses of several participants, in the receiver's frame.
#[derive(Clone, PartialEq, Default)]
pub struct PoseBatch {
    /// Decoded poses (what a receiver reads; a sender may fill these too).
    pub poses: Vec<ParticipantPose>,
    /// Poses encoded beforehand, sent before `poses`; empty after decoding.
    pub encoded: Vec<EncodedPose>,
}

impl PoseBatch {
    /// Number of poses in the batch.
    pub fn len(&self) -> usize {
        self.poses.len() + self.encoded.len()
    }

    /// Whether the batch holds no pose.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl fmt::Debug for PoseBatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PoseBatch").field("poses", &self.poses).field("encoded", &self.encoded.len()).finish()
    }
}

/// One `ParticipantPose`, encoded once; cloning shares the bytes.
#[derive(Clone, PartialEq, Eq)]
pub struct EncodedPose(Bytes);

impl EncodedPose {
    /// Encodes `pose`.
    pub fn new(pose: &ParticipantPose) -> Self {
        Self(Bytes::from(pose.encode_to_vec()))
    }

    /// Decodes the pose again (tests, logs).
    pub fn decode(&self) -> Result<ParticipantPose, DecodeError> {
        ParticipantPose::decode(self.0.clone())
    }

    /// Encoded size in bytes.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether the encoding is empty (a pose with every field at its default).
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl fmt::Debug for EncodedPose {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "EncodedPose({} bytes)", self.0.len())
    }
}

const POSES: u32 = 1;

impl Message for PoseBatch {
    fn encode_raw(&self, buf: &mut impl BufMut) {
        for e in &self.encoded {
            encoding::encode_key(POSES, WireType::LengthDelimited, buf);
            encoding::encode_varint(e.0.len() as u64, buf);
            buf.put_slice(&e.0);
        }
        encoding::message::encode_repeated(POSES, &self.poses, buf);
    }

    fn merge_field(
        &mut self,
        tag: u32,
        wire_type: WireType,
        buf: &mut impl Buf,
        ctx: DecodeContext,
    ) -> Result<(), DecodeError> {
        if tag == POSES {
            encoding::message::merge_repeated(wire_type, &mut self.poses, buf, ctx).map_err(|mut e| {
                e.push("PoseBatch", "poses");
                e
            })
        } else {
            encoding::skip_field(wire_type, tag, buf, ctx)
        }
    }

    fn encoded_len(&self) -> usize {
        let pre: usize = self
            .encoded
            .iter()
            .map(|e| encoding::key_len(POSES) + encoding::encoded_len_varint(e.0.len() as u64) + e.0.len())
            .sum();
        pre + encoding::message::encoded_len_repeated(POSES, &self.poses)
    }

    fn clear(&mut self) {
        self.poses.clear();
        self.encoded.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::v1 as pb;

    fn pose(id: &str, x: f64) -> ParticipantPose {
        let t = pb::RigidTransform {
            from_frame: "head".into(),
            to_frame: "m_r".into(),
            translation: Some(pb::Vector3 { x, y: -1.0, z: 0.5 }),
            rotation: Some(pb::Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
        };
        ParticipantPose {
            participant_id: id.into(),
            pose: Some(pb::PoseSample { head: Some(t), ..Default::default() }),
        }
    }

    #[test]
    fn pre_encoded_poses_decode_as_ordinary_ones() {
        let batch = PoseBatch {
            poses: vec![pose("c", 3.0)],
            encoded: vec![EncodedPose::new(&pose("a", 1.0)), EncodedPose::new(&pose("b", 2.0))],
        };
        let bytes = batch.encode_to_vec();
        assert_eq!(bytes.len(), batch.encoded_len());
        let back = PoseBatch::decode(bytes.as_slice()).expect("decodes");
        assert_eq!(back.poses, vec![pose("a", 1.0), pose("b", 2.0), pose("c", 3.0)]);
        assert!(back.encoded.is_empty());
        // Same bytes as a batch of decoded poses.
        assert_eq!(bytes, PoseBatch { poses: back.poses.clone(), encoded: vec![] }.encode_to_vec());
        assert_eq!(EncodedPose::new(&pose("a", 1.0)).decode().ok(), Some(pose("a", 1.0)));
    }

    /// The whole `sim.v1` package as prost-build generates it without the
    /// `extern_path` (build.rs writes it to `OUT_DIR/wire_check`).
    #[allow(clippy::all, clippy::pedantic, missing_debug_implementations, dead_code)]
    mod generated {
        include!(concat!(env!("OUT_DIR"), "/wire_check/sim.v1.rs"));
    }

    /// A pose of the generated package, and the same pose as ours (by its bytes).
    fn generated_pose(id: &str, x: f64) -> (generated::ParticipantPose, ParticipantPose) {
        let ours = pose(id, x);
        let theirs = generated::ParticipantPose::decode(ours.encode_to_vec().as_slice()).expect("same message");
        assert_eq!(theirs.participant_id, id);
        (theirs, ours)
    }

    #[test]
    fn byte_for_byte_the_generated_message() {
        let (theirs, ours): (Vec<_>, Vec<_>) =
            [("a", 1.0), ("b", -2.5), ("c", 3.25)].iter().map(|(id, x)| generated_pose(id, *x)).unzip();
        let generated = generated::PoseBatch { poses: theirs.clone() }.encode_to_vec();
        // Every split between pre-encoded and decoded poses is the generated encoding.
        for k in 0..=ours.len() {
            let split =
                PoseBatch { poses: ours[k..].to_vec(), encoded: ours[..k].iter().map(EncodedPose::new).collect() };
            assert_eq!(split.encoded_len(), generated.len(), "split at {k}");
            assert_eq!(split.encode_to_vec(), generated, "split at {k}");
        }
        assert_eq!(PoseBatch::decode(generated.as_slice()).expect("decodes").poses, ours);
        let split = PoseBatch { poses: vec![], encoded: ours.iter().map(EncodedPose::new).collect() };
        assert_eq!(generated::PoseBatch::decode(split.encode_to_vec().as_slice()).expect("decodes").poses, theirs);
        // And inside the generated JoinResponse.
        let join = generated::JoinResponse {
            seq: 9,
            message: Some(generated::join_response::Message::Poses(generated::PoseBatch { poses: theirs })),
        };
        let back = pb::JoinResponse::decode(join.encode_to_vec().as_slice()).expect("decodes");
        let ours_join = pb::JoinResponse { seq: 9, message: Some(pb::join_response::Message::Poses(split)) };
        assert_eq!(ours_join.encode_to_vec(), join.encode_to_vec());
        assert!(matches!(back.message, Some(pb::join_response::Message::Poses(b)) if b.poses == ours));
    }

    #[test]
    fn inside_a_join_response() {
        let msg = pb::JoinResponse {
            seq: 7,
            message: Some(pb::join_response::Message::Poses(PoseBatch {
                poses: vec![],
                encoded: vec![EncodedPose::new(&pose("a", 1.0))],
            })),
        };
        let back = pb::JoinResponse::decode(msg.encode_to_vec().as_slice()).expect("decodes");
        match back.message {
            Some(pb::join_response::Message::Poses(b)) => assert_eq!(b.poses, vec![pose("a", 1.0)]),
            other => panic!("expected poses, got {other:?}"),
        }
        assert_eq!(back.seq, 7);
    }

    #[test]
    fn truncated_input_is_an_error() {
        let bytes = PoseBatch { poses: vec![pose("a", 1.0)], encoded: vec![] }.encode_to_vec();
        assert!(PoseBatch::decode(&bytes[..bytes.len() - 3]).is_err());
    }
}
