//! Loop closure end to end (thesis §4.3): a device localized against rendered
//! RGB-D anchors joins a live session with its stored alignment; the robot's
//! map is corrected (`UpdateReferencePoses` moves the anchors); the
//! localization service recomputes the alignment without re-matching and tells
//! the session, which moves the participant to the new alignment, so the VR
//! user sees its head where the corrected map puts it.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sim_geometry::camera::PinholeCamera;
use sim_kit::convert;
use sim_proto::v1 as pb;
use sim_proto::v1::join_request::Message as In;
use sim_proto::v1::join_response::Message as Out;
use sim_proto::v1::localization_service_client::LocalizationServiceClient;
use sim_scene::{RenderOptions, SensorNoise, render_pinhole};
use sim_tests::session::{self, Peer, iso_of};
use sim_tests::*;

const SITE: &str = "lc";

fn png_rgb(rgb: &[u8], w: u32, h: u32) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header().unwrap().write_image_data(rgb).unwrap();
    out
}

fn intrinsics(c: &PinholeCamera) -> pb::PinholeIntrinsics {
    pb::PinholeIntrinsics { fx: c.fx, fy: c.fy, cx: c.cx, cy: c.cy, width: c.width, height: c.height, distortion: None }
}

async fn join(sb: &Sandbox, tok: &str, device: &str, frame: &str, alignment: &str) -> Peer {
    let kind = if alignment.is_empty() { pb::ParticipantKind::VrHeadset } else { pb::ParticipantKind::MrHeadset };
    let h = session::hello(&format!("sites/{SITE}/inspections/visit"), kind, device, frame, alignment);
    let p = session::join(sb, tok, h).await.unwrap();
    assert_eq!(p.snapshot.aligned, !alignment.is_empty() || frame == "m_r");
    p
}

#[tokio::test]
async fn loop_closure_moves_live_participants_to_the_recomputed_alignment() {
    let sb = Sandbox::start().await;
    site(&sb, SITE).await;
    let mut ms = sb.map_store();
    let map = ms
        .create_map(authed(
            BOOTSTRAP,
            pb::CreateMapRequest {
                parent: format!("sites/{SITE}"),
                map: Some(pb::Map {
                    display_name: "slam".into(),
                    kind: pb::MapKind::PointCloud as i32,
                    frame: "m_r".into(),
                    ..Default::default()
                }),
                map_id: "main".into(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap()
        .into_inner();
    ms.create_structure(authed(
        BOOTSTRAP,
        pb::CreateStructureRequest {
            parent: format!("sites/{SITE}"),
            structure: Some(pb::Structure {
                display_name: "bridge".into(),
                structure_type: "bridge".into(),
                ..Default::default()
            }),
            structure_id: "bridge".into(),
            request_id: String::new(),
        },
    ))
    .await
    .unwrap();
    ms.create_inspection(authed(
        BOOTSTRAP,
        pb::CreateInspectionRequest {
            parent: format!("sites/{SITE}"),
            inspection: Some(pb::Inspection {
                structure: format!("sites/{SITE}/structures/bridge"),
                map: map.name.clone(),
                display_name: "visit".into(),
                ..Default::default()
            }),
            inspection_id: "visit".into(),
            request_id: String::new(),
        },
    ))
    .await
    .unwrap();

    // Two RGB-D anchors of the rendered bridge (synthetic, exact poses).
    let bridge = sim_scene::library::bridge_abutment_with(&sim_scene::library::BridgeConfig {
        use_photos: false,
        ..Default::default()
    })
    .unwrap();
    let orbit = bridge.trajectory(72);
    let cam = PinholeCamera::from_hfov(640, 480, 60.0);
    let mut loc = LocalizationServiceClient::new(sb.channel.clone());
    let mut anchors = Vec::new();
    for (i, pose) in [&orbit[0], &orbit[2]].into_iter().enumerate() {
        let opts = RenderOptions {
            noise: Some(SensorNoise { rgb_sigma: 2.0, depth_sigma_m: 0.01, seed: i as u64 }),
            ..Default::default()
        };
        let f = render_pinhole(&bridge.scene, &cam, pose, &opts);
        let view = pb::RgbdView {
            image: Some(pb::EncodedImage {
                encoding: pb::ImageEncoding::Png as i32,
                data: png_rgb(&f.rgb, f.width, f.height),
            }),
            depth: Some(pb::DepthImage {
                encoding: pb::DepthEncoding::RawF32Le as i32,
                data: f.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect(),
                width: f.width,
                height: f.height,
                units_per_metre: 0.0,
            }),
            camera: Some(intrinsics(&cam)),
            reference_pose: Some(convert::rigid_to_pb("c_r", "m_r", pose)),
        };
        let req = pb::CreateAnchorRequest {
            parent: map.name.clone(),
            source: Some(pb::create_anchor_request::Source::Rgbd(view)),
            ..Default::default()
        };
        anchors.push(loc.create_anchor(authed(BOOTSTRAP, req)).await.unwrap().into_inner());
    }

    // The headset localizes: its camera at T_cq^mq in its own map m_q.
    let t_cq_mq = Isometry3::from_parts(
        Translation3::new(0.4, -0.2, 1.1),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
    );
    let f = render_pinhole(&bridge.scene, &cam, &orbit[1], &RenderOptions::default());
    let req = pb::LocalizeRequest {
        map: map.name.clone(),
        device_id: "mr-1".into(),
        image: Some(pb::EncodedImage {
            encoding: pb::ImageEncoding::Png as i32,
            data: png_rgb(&f.rgb, f.width, f.height),
        }),
        camera: Some(intrinsics(&cam)),
        local_pose: Some(convert::rigid_to_pb("c_q", "m_q", &t_cq_mq)),
        ..Default::default()
    };
    let r = loc.localize(authed(BOOTSTRAP, req)).await.unwrap().into_inner();
    assert_eq!(r.verdict, pb::LocalizationVerdict::Localized as i32, "{}", r.message);
    assert!(!r.alignment_name.is_empty());
    let t_mq_mr = iso_of(r.alignment.as_ref().unwrap());

    let mut mr = join(&sb, BOOTSTRAP, "mr-1", "m_q", &r.alignment_name).await;
    let mut vr = join(&sb, BOOTSTRAP, "vr-1", "m_r", "").await;

    // Loop closure: the robot's map is corrected by a rigid shift of both anchors.
    let shift = Isometry3::from_parts(
        Translation3::new(0.25, -0.1, 0.05),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.02),
    );
    let updates = anchors
        .iter()
        .map(|a| pb::AnchorPoseUpdate {
            anchor: a.name.clone(),
            reference_pose: Some(convert::rigid_to_pb(
                "c_r",
                "m_r",
                &(shift * iso_of(a.reference_pose.as_ref().unwrap())),
            )),
        })
        .collect();
    let out = loc
        .update_reference_poses(authed(BOOTSTRAP, pb::UpdateReferencePosesRequest { map: map.name.clone(), updates }))
        .await
        .unwrap()
        .into_inner();
    assert_eq!(out.recomputed_alignments.len(), 1);
    let new_name = out.recomputed_alignments[0].name.clone();
    let t_new = iso_of(out.recomputed_alignments[0].transform.as_ref().unwrap());
    // Every anchor moved by `shift`, so the device's map moves by it too.
    let expect = shift * t_mq_mr;
    assert!((t_new.translation.vector - expect.translation.vector).norm() < 1e-6, "{t_new:?} vs {expect:?}");

    // The session moves mr-1 to the new alignment; vr-1 is told and sees its head there.
    let sup =
        mr.until("alignment superseded", |m| if let Out::AlignmentSuperseded(s) = m { Some(s) } else { None }).await;
    assert_eq!(
        (sup.old_alignment.as_str(), sup.new_alignment.as_str()),
        (r.alignment_name.as_str(), new_name.as_str())
    );
    mr.until("snapshot in the new frame", |m| matches!(m, Out::Snapshot(s) if s.aligned).then_some(())).await;
    vr.until("mr-1 realigned", |m| matches!(m, Out::AlignmentChanged(a) if a.participant_id == "mr-1").then_some(()))
        .await;
    // Poses are a latest-wins stream: mr-1 keeps sending, as a headset does.
    let head = Isometry3::translation(0.0, 0.0, 1.7);
    let sample = pb::PoseSample { head: Some(convert::rigid_to_pb("head", "m_q", &head)), ..Default::default() };
    let tx = mr.tx.clone();
    let sender = tokio::spawn(async move {
        for _ in 0..200 {
            if tx.send(pb::JoinRequest { message: Some(In::Pose(sample.clone())) }).await.is_err() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
    let seen = vr
        .until("mr-1 head", |m| match m {
            Out::Poses(b) => {
                b.poses.into_iter().find(|p| p.participant_id == "mr-1").and_then(|p| p.pose).and_then(|s| s.head)
            }
            _ => None,
        })
        .await;
    assert!((iso_of(&seen).translation.vector - (t_new * head).translation.vector).norm() < 1e-9);
    sender.abort();
    sb.stop().await;
}
