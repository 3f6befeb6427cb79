//! Through real gRPC against the real map store on PostgreSQL/PostGIS, on
//! rendered sim-scene bridge views with exact truth: batch anchors from a
//! mapping run, rig (MSL) and panorama localization, the PostGIS position
//! hint, 16-bit PNG depth, and bad depth / huge images.
#![allow(clippy::unwrap_used)]

mod common;

use common::stack::Stack;
use common::*;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use sim_geometry::camera::Equirectangular;
use sim_kit::convert::rigid;
use sim_proto::v1 as pb;
use sim_scene::{RenderOptions, render_equirect};
use tonic::Code;

const BUDGET: u64 = 40_000_000;

fn localize_req(
    map: &str,
    cam: &sim_geometry::camera::PinholeCamera,
    f: &sim_scene::Frame,
    local: &Isometry3<f64>,
) -> pb::LocalizeRequest {
    pb::LocalizeRequest {
        map: map.into(),
        image: image(f),
        camera: Some(intrinsics(cam)),
        local_pose: pose_pb("c_q", "m_q", local),
        ..Default::default()
    }
}

fn localized(r: &pb::LocalizeResponse) -> bool {
    r.verdict == pb::LocalizationVerdict::Localized as i32
}

async fn create_rgbd(s: &mut Stack, id: &str, view: pb::RgbdView) -> Result<pb::Anchor, tonic::Status> {
    let req = pb::CreateAnchorRequest {
        parent: s.map.clone(),
        anchor_id: id.into(),
        source: Some(pb::create_anchor_request::Source::Rgbd(view)),
        ..Default::default()
    };
    s.loc.create_anchor(req).await.map(|a| a.into_inner())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn batch_anchors_sample_a_mapping_run_and_localize_a_query() {
    let mut s = Stack::start(BUDGET).await;
    let cam = camera(320, 240, 60.0);
    let poses = orbit(); // 5° apart on a 5 m circle, each looking at the pier
    let mut frames: Vec<pb::RgbdView> = (0..12).map(|i| rgbd_view(&cam, &poses[i], i as u64)).collect();
    // Frame 6 lost its depth (e.g. a LiDAR dropout): it must be skipped, not fail the run.
    let d = frames[6].depth.as_mut().unwrap();
    d.data = vec![0; d.data.len()];
    let req = pb::BatchCreateAnchorsRequest {
        parent: s.map.clone(),
        frames,
        // 15° between kept frames: 0, 3, (6 skipped), 9; 10° from 9 to 11 is too little.
        min_rotation_deg: 12.0,
        ..Default::default()
    };
    let out = s.loc.batch_create_anchors(req).await.unwrap().into_inner();
    println!("batch: kept frames {:?}, {} anchors", out.kept_frames, out.anchors.len());
    assert_eq!(out.kept_frames, vec![0, 3, 9]);
    assert_eq!(out.anchors.len(), 3);
    // Stored with their poses: the anchor of frame 3 sits where camera 3 was.
    let p3 = rigid("p", out.anchors[1].reference_pose.as_ref()).unwrap().iso;
    assert!(cm(&p3, &poses[3]).0 < 1e-6);
    let r = pb::ListAnchorsRequest { parent: s.map.clone(), page_size: 50, ..Default::default() };
    assert_eq!(s.store.list_anchors(r).await.unwrap().into_inner().anchors.len(), 3);

    // A query between two kept frames localizes against the batch's anchors.
    let q = render(&cam, &poses[4], 0.0, 40);
    let r = localize_req(&s.map, &cam, &q, &Isometry3::identity());
    let resp = s.loc.localize(r).await.unwrap().into_inner();
    assert!(localized(&resp), "{}", resp.message);
    let est = rigid("q", resp.query_pose.as_ref()).unwrap().iso;
    let (dt, dr) = cm(&est, &poses[4]);
    println!(
        "batch-anchor SSL: {} inliers, err {dt:.2} cm {dr:.3} deg, anchors {:?}",
        resp.inlier_count, resp.anchors_used
    );
    assert!(dt < 2.0 && dr < 1.0, "{dt} cm {dr} deg");

    // Every frame without depth: FAILED_PRECONDITION naming the frames.
    let mut f = rgbd_view(&cam, &poses[0], 1);
    let d = f.depth.as_mut().unwrap();
    d.data = vec![0; d.data.len()];
    let r = pb::BatchCreateAnchorsRequest { parent: s.map.clone(), frames: vec![f], ..Default::default() };
    let e = s.loc.batch_create_anchors(r).await.unwrap_err();
    assert_eq!(e.code(), Code::FailedPrecondition, "{}", e.message());
    assert!(e.message().contains("frames[0]"), "{}", e.message());
    s.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rig_localizes_when_only_some_cameras_overlap_an_anchor() {
    let mut s = Stack::start(BUDGET).await;
    let cam = camera(512, 384, 60.0);
    let poses = orbit();
    let a0 = create_rgbd(&mut s, "a0", rgbd_view(&cam, &poses[0], 0)).await.unwrap();
    // The device's own map m_q is offset from the reference map m_r.
    let mq_from_mr =
        Isometry3::from_parts(Translation3::new(3.0, 1.0, -0.5), UnitQuaternion::from_euler_angles(0.05, -0.1, 0.7));
    let cams = [poses[1], turned(&poses[1], 15.0, 0.0), turned(&poses[1], 100.0, 0.0)];
    let frames: Vec<sim_scene::Frame> =
        cams.iter().enumerate().map(|(i, c)| render(&cam, c, 0.0, 50 + i as u64)).collect();

    // Camera 2 looks away from the pier: alone it is not localized.
    let r = localize_req(&s.map, &cam, &frames[2], &(mq_from_mr * cams[2]));
    let alone = s.loc.localize(r).await.unwrap().into_inner();
    println!("camera 2 alone: {} ({} inliers)", alone.message, alone.inlier_count);
    assert!(!localized(&alone));

    let images = cams
        .iter()
        .zip(&frames)
        .map(|(c, f)| pb::RigImage {
            image: image(f),
            camera: Some(intrinsics(&cam)),
            local_pose: pose_pb("c_q", "m_q", &(mq_from_mr * c)),
        })
        .collect();
    let req = pb::LocalizeRigRequest { map: s.map.clone(), device_id: "rig-1".into(), images, ..Default::default() };
    let resp = s.loc.localize_rig(req).await.unwrap().into_inner();
    assert!(localized(&resp), "{}", resp.message);
    assert_eq!(resp.anchors_used, vec![a0.name.clone()]);
    // Reported pose: camera 0 in the reference map; alignment: m_q -> m_r.
    let q0 = rigid("q", resp.query_pose.as_ref()).unwrap();
    let (dt, dr) = cm(&q0.iso, &cams[0]);
    let al = rigid("a", resp.alignment.as_ref()).unwrap();
    assert_eq!((al.from_frame.as_str(), al.to_frame.as_str()), ("m_q", "m_r"));
    let (at, ar) = cm(&al.iso, &mq_from_mr.inverse());
    println!(
        "gRPC rig: {} inliers, camera 0 err {dt:.2} cm {dr:.3} deg, alignment err {at:.2} cm {ar:.3} deg, fiducial {:.2} cm",
        resp.inlier_count,
        fiducial_error_cm(&q0.iso, &cams[0])
    );
    assert!(dt < 3.0 && dr < 1.0, "{dt} cm {dr} deg");
    assert!(resp.alignment_name.starts_with("sites/s1/alignments/"), "{}", resp.alignment_name);
    // Mismatched rig: cameras posed into different device maps.
    let mut bad = pb::LocalizeRigRequest { map: s.map.clone(), ..Default::default() };
    for (i, f) in frames.iter().take(2).enumerate() {
        let to = if i == 0 { "m_q" } else { "m_other" };
        bad.images.push(pb::RigImage {
            image: image(f),
            camera: Some(intrinsics(&cam)),
            local_pose: pose_pb("c_q", to, &cams[i]),
        });
    }
    let e = s.loc.localize_rig(bad).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("images[1].local_pose.to_frame"), "{}", e.message());
    s.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn panorama_localizes_over_grpc_and_is_stored_in_place() {
    let mut s = Stack::start(BUDGET).await;
    let cam = camera(384, 384, 90.0);
    let poses = orbit();
    create_rgbd(&mut s, "a0", rgbd_view(&cam, &poses[0], 0)).await.unwrap();
    create_rgbd(&mut s, "a2", rgbd_view(&cam, &poses[2], 2)).await.unwrap();
    let pano_pose = poses[1];
    let f = render_equirect(&bridge().scene, &Equirectangular::new(1024, 512), &pano_pose, &RenderOptions::default());
    let req = pb::LocalizePanoramaRequest {
        map: s.map.clone(),
        image: image(&f),
        cubemap_faces: 4,
        panorama_id: "p1".into(),
        ..Default::default()
    };
    let out = s.loc.localize_panorama(req).await.unwrap().into_inner();
    let res = out.result.unwrap();
    assert!(localized(&res), "{}", res.message);
    let est = rigid("q", res.query_pose.as_ref()).unwrap().iso;
    let (dt, dr) = cm(&est, &pano_pose);
    println!(
        "gRPC panorama: {} inliers, err {dt:.2} cm {dr:.3} deg, fiducial {:.2} cm",
        res.inlier_count,
        fiducial_error_cm(&est, &pano_pose)
    );
    assert!(dt < 5.0 && dr < 1.0, "{dt} cm {dr} deg");
    // Stored as a panorama resource at the estimated pose, readable from the map store.
    let p = out.panorama.unwrap();
    assert_eq!(p.name, format!("{}/panoramas/p1", s.map));
    let r = pb::GetPanoramaRequest { name: p.name.clone() };
    let back = s.store.get_panorama(r).await.unwrap().into_inner();
    let stored = rigid("p", back.pose.as_ref()).unwrap().iso;
    assert!(cm(&stored, &est).0 < 1e-6);
    assert_eq!(back.camera.map(|c| (c.width, c.height)), Some((1024, 512)));
    // Not 2:1: INVALID_ARGUMENT.
    let r = pb::LocalizePanoramaRequest {
        map: s.map.clone(),
        image: image(&render(&cam, &poses[0], 0.0, 1)),
        ..Default::default()
    };
    let e = s.loc.localize_panorama(r).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("2:1"), "{}", e.message());
    s.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn position_hint_restricts_the_candidate_anchors() {
    let mut s = Stack::start(BUDGET).await;
    let cam = camera(320, 240, 60.0);
    let poses = orbit();
    let near = create_rgbd(&mut s, "near", rgbd_view(&cam, &poses[0], 0)).await.unwrap();
    // The far anchor is on the other side of the pier, 10 m away. The rendered
    // pier is symmetric with repeating procedural texture, so the far view
    // looks like the near one (perceptual aliasing): alone it "localizes" the
    // query 10 m off with a clean fit (~170 inliers, RMS ~1 px). Telling such
    // places apart is what the rough position hint is for.
    let _far = create_rgbd(&mut s, "far", rgbd_view(&cam, &poses[36], 36)).await.unwrap();
    let q = render(&cam, &poses[1], 0.0, 9);
    let hint = |p: &Isometry3<f64>, r: f64| {
        let t = p.translation.vector;
        Some(pb::PositionHint { position: Some(pb::Vector3 { x: t.x, y: t.y, z: t.z }), radius_m: r })
    };
    let mut ask = async |h: Option<pb::PositionHint>| {
        let mut req = localize_req(&s.map, &cam, &q, &Isometry3::identity());
        req.position_hint = h;
        s.loc.localize(req).await.unwrap().into_inner()
    };
    // Without a hint both anchors are candidates.
    let r = ask(None).await;
    println!("no hint: {} {:?}", r.message, r.anchors_used);
    assert!(localized(&r), "{}", r.message);
    // Near the query: only the near anchor is a candidate (the far one shows
    // surfaces that face away from the hint).
    let r = ask(hint(&poses[1], 2.0)).await;
    println!("hint at the query: {} {:?}", r.message, r.anchors_used);
    assert!(localized(&r), "{}", r.message);
    assert_eq!(r.anchors_used, vec![near.name.clone()]);
    let (dt, _) = cm(&rigid("q", r.query_pose.as_ref()).unwrap().iso, &poses[1]);
    assert!(dt < 2.0, "{dt} cm");
    // Near the far anchor: the hint keeps anchors by what their points show
    // (issue 16), and the near anchor also shows the far abutment, which is
    // in view from there; so both stay candidates and retrieval picks the
    // right one (the far anchor alone would give the aliased answer 10 m off).
    let r = ask(hint(&poses[36], 2.0)).await;
    let off = r.query_pose.as_ref().map(|p| cm(&rigid("q", Some(p)).unwrap().iso, &poses[1]).0);
    println!("hint at the far anchor: {} {:?}, {off:?} cm from the truth", r.message, r.anchors_used);
    assert!(localized(&r), "{}", r.message);
    assert_eq!(r.anchors_used, vec![near.name.clone()]);
    assert!(off.unwrap() < 2.0, "{off:?}");
    // Nowhere near any anchor: no candidates at all.
    let away = Isometry3::translation(100.0, 100.0, 0.0);
    let r = ask(hint(&away, 5.0)).await;
    assert_eq!(r.verdict, pb::LocalizationVerdict::NotLocalized as i32);
    assert_eq!(r.failure, pb::LocalizationFailure::NoCandidateAnchors as i32, "{}", r.message);
    assert!(r.anchors_used.is_empty());
    s.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn png16_depth_at_tum_scale_and_bad_depth_or_huge_images() {
    let mut s = Stack::start(BUDGET).await;
    let cam = camera(320, 240, 60.0);
    let poses = orbit();
    let f = render(&cam, &poses[0], 0.01, 3);
    let png_depth = |units: f64, frame: &sim_scene::Frame| pb::DepthImage {
        encoding: pb::DepthEncoding::Png16 as i32,
        data: depth_png16(frame, units),
        width: frame.width,
        height: frame.height,
        units_per_metre: units,
    };
    let view = |depth: pb::DepthImage| pb::RgbdView {
        image: image(&f),
        depth: Some(depth),
        camera: Some(intrinsics(&cam)),
        reference_pose: pose_pb("c_r", "m_r", &poses[0]),
    };
    // TUM-style 16-bit PNG at 5000 units per metre.
    let a = create_rgbd(&mut s, "png16", view(png_depth(5000.0, &f))).await.unwrap();
    assert!(a.keypoint_count >= 100, "{}", a.keypoint_count);
    let q = render(&cam, &poses[1], 0.0, 4);
    let r = localize_req(&s.map, &cam, &q, &Isometry3::identity());
    let resp = s.loc.localize(r).await.unwrap().into_inner();
    assert!(localized(&resp), "{}", resp.message);
    let (dt, dr) = cm(&rigid("q", resp.query_pose.as_ref()).unwrap().iso, &poses[1]);
    println!("png16 anchor: {} points, query err {dt:.2} cm {dr:.3} deg", a.keypoint_count);
    assert!(dt < 3.0 && dr < 1.0, "{dt} cm {dr} deg");

    // The same PNG declared at 1 unit per metre: kilometres of depth -> wrong scale.
    let mut d = png_depth(5000.0, &f);
    d.units_per_metre = 1.0;
    let e = create_rgbd(&mut s, "", view(d)).await.unwrap_err();
    println!("wrong scale: {}", e.message());
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("depth scale is wrong") && e.message().contains("units_per_metre"), "{}", e.message());
    // Float depth in millimetres instead of metres.
    let mut d = depth_f32(&f);
    d.data = f.depth_m.iter().flat_map(|v| (v * 1000.0).to_le_bytes()).collect();
    let e = create_rgbd(&mut s, "", view(d)).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("metres"), "{}", e.message());
    // A half-size depth PNG (declared at its true size, then at the image size).
    let small = render(&camera(160, 120, 60.0), &poses[0], 0.0, 3);
    let e = create_rgbd(&mut s, "", view(png_depth(5000.0, &small))).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("depth size 160x120 does not match image size 320x240"), "{}", e.message());
    let mut d = png_depth(5000.0, &small);
    (d.width, d.height) = (320, 240);
    let e = create_rgbd(&mut s, "", view(d)).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("expected a 320x240 PNG"), "{}", e.message());
    // Zero scale is rejected before any decoding.
    let mut d = png_depth(5000.0, &f);
    d.units_per_metre = 0.0;
    let e = create_rgbd(&mut s, "", view(d)).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("units_per_metre"), "{}", e.message());
    // So is a NaN pose, naming the field.
    let mut v = view(png_depth(5000.0, &f));
    v.reference_pose.as_mut().unwrap().translation.as_mut().unwrap().x = f64::NAN;
    let e = create_rgbd(&mut s, "", v).await.unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{}", e.message());
    assert!(e.message().contains("rgbd.reference_pose") && e.message().contains("finite"), "{}", e.message());

    // A PNG header declaring 100000 x 100000 pixels: RESOURCE_EXHAUSTED, as query and as depth.
    let mut bomb = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A, 0, 0, 0, 13, b'I', b'H', b'D', b'R'];
    bomb.extend_from_slice(&100_000u32.to_be_bytes());
    bomb.extend_from_slice(&100_000u32.to_be_bytes());
    bomb.extend_from_slice(&[8, 0, 0, 0, 0, 0, 0, 0, 0]);
    let mut req = localize_req(&s.map, &cam, &q, &Isometry3::identity());
    req.image = Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: bomb.clone() });
    let e = s.loc.localize(req).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    assert!(e.message().contains("pixel budget"), "{}", e.message());
    let mut d = png_depth(5000.0, &f);
    d.data = bomb;
    let e = create_rgbd(&mut s, "", view(d)).await.unwrap_err();
    println!("huge depth: {:?} {}", e.code(), e.message());
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    assert!(e.message().contains("pixel budget"), "{}", e.message());
    s.finish().await;
}
