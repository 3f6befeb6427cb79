//! `Measure` with `surface = map` through the gateway: the site map's PLY mesh
//! asset is uploaded to the real map store (PostGIS + object store), then the
//! segmentation service downloads, checks, parses and ray casts it.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
use sim_proto::v1 as pb;
use sim_proto::v1::segmentation_service_client::SegmentationServiceClient;
use sim_proto::v1::upload_map_asset_request::Payload;
use sim_tests::*;
use tonic::Code;

/// Binary little-endian PLY as documented for mesh assets: `float x y z`,
/// `list uchar int vertex_indices` (written here independently of the service's writer).
fn ply(vertices: &[[f32; 3]], faces: &[[i32; 3]]) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        vertices.len(),
        faces.len()
    )
    .into_bytes();
    for v in vertices {
        v.iter().for_each(|c| out.extend_from_slice(&c.to_le_bytes()));
    }
    for f in faces {
        out.push(3);
        f.iter().for_each(|i| out.extend_from_slice(&i.to_le_bytes()));
    }
    out
}

/// A 4 m x 4 m wall at depth `z` in front of the origin.
fn wall(z: f32) -> Vec<u8> {
    ply(&[[-2.0, -2.0, z], [2.0, -2.0, z], [2.0, 2.0, z], [-2.0, 2.0, z]], &[[0, 1, 2], [0, 2, 3]])
}

async fn create_map(sb: &Sandbox, site: &str, id: &str) -> pb::Map {
    sb.map_store()
        .create_map(authed(
            BOOTSTRAP,
            pb::CreateMapRequest {
                parent: format!("sites/{site}"),
                map: Some(pb::Map {
                    display_name: id.into(),
                    kind: pb::MapKind::Mesh as i32,
                    frame: "m_r".into(),
                    ..Default::default()
                }),
                map_id: id.into(),
                request_id: String::new(),
            },
        ))
        .await
        .unwrap()
        .into_inner()
}

async fn upload(sb: &Sandbox, map: &str, id: &str, media_type: &str, data: Vec<u8>) -> pb::MapAsset {
    let meta = pb::MapAssetMetadata {
        parent: map.into(),
        asset_id: id.into(),
        media_type: media_type.into(),
        size_bytes: data.len() as i64,
        ..Default::default()
    };
    let mut msgs = vec![pb::UploadMapAssetRequest { payload: Some(Payload::Metadata(meta)) }];
    msgs.extend(data.chunks(64).map(|c| pb::UploadMapAssetRequest { payload: Some(Payload::Chunk(c.to_vec())) }));
    sb.map_store().upload_map_asset(authed(BOOTSTRAP, tokio_stream::iter(msgs))).await.unwrap().into_inner()
}

/// 100 px square at the image centre, camera at the map origin looking along +z
/// (f = 500 px): at depth z its side is 0.2 z m.
fn request(map: &str, to_frame: &str) -> pb::MeasureRequest {
    let pt = |x: f64, y: f64| pb::Point2 { x, y };
    pb::MeasureRequest {
        boundary: Some(pb::Polygon2 {
            points: vec![pt(270.0, 190.0), pt(370.0, 190.0), pt(370.0, 290.0), pt(270.0, 290.0)],
        }),
        camera: Some(pb::PinholeIntrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
            distortion: None,
        }),
        camera_pose: Some(pb::RigidTransform {
            from_frame: "c".into(),
            to_frame: to_frame.into(),
            rotation: Some(pb::Quaternion { w: 1.0, x: 0.0, y: 0.0, z: 0.0 }),
            translation: Some(v(0.0, 0.0, 0.0)),
        }),
        surface: Some(pb::measure_request::Surface::Map(map.into())),
        kind: pb::MeasureKind::Area as i32,
        ..Default::default()
    }
}

#[tokio::test]
async fn measure_against_a_stored_site_map() {
    let sb = Sandbox::start().await;
    site(&sb, "s1").await;
    let tok = sb.token(pb::Role::Inspector, &["s1"]).await;
    let mut seg = SegmentationServiceClient::new(sb.channel.clone());

    let map = create_map(&sb, "s1", "wall").await;
    upload(&sb, &map.name, "scan-1", "image/png", b"\x89PNG not a mesh".to_vec()).await;
    // Only a PNG asset: FAILED_PRECONDITION naming what is there.
    let e = seg.measure(authed(&tok, request(&map.name, "m_r"))).await.expect_err("no mesh");
    assert_eq!(e.code(), Code::FailedPrecondition, "{}", e.message());
    assert!(e.message().contains("has no mesh asset") && e.message().contains("scan-1 (image/png)"), "{}", e.message());

    upload(&sb, &map.name, "scan-2", "application/vnd.ply", wall(2.0)).await;
    for round in 0..2 {
        // Second round: served from the cache (same map version, asset and digest).
        let r = seg.measure(authed(&tok, request(&map.name, "m_r"))).await.expect("measure").into_inner();
        assert!((r.area_m2 - 0.16).abs() < 1e-6, "round {round}: {}", r.area_m2);
        assert_eq!((r.rays_total, r.rays_missed), (4, 0));
        assert_eq!(r.boundary.map(|b| b.frame).as_deref(), Some("m_r"));
    }
    // A newer mesh asset replaces the surface: the wall moved to 4 m (0.8 m side).
    upload(&sb, &map.name, "scan-3", "model/ply", wall(4.0)).await;
    let r = seg.measure(authed(&tok, request(&map.name, "m_r"))).await.expect("measure").into_inner();
    assert!((r.area_m2 - 0.64).abs() < 1e-5, "{}", r.area_m2);

    // The camera pose in another frame than the map's.
    let e = seg.measure(authed(&tok, request(&map.name, "m_q"))).await.expect_err("frame");
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("is not the frame \"m_r\""), "{}", e.message());

    // Unknown map: the store's NOT_FOUND.
    let e = seg.measure(authed(&tok, request("sites/s1/maps/nope", "m_r"))).await.expect_err("unknown");
    assert_eq!(e.code(), Code::NotFound, "{}", e.message());

    // A map without any asset.
    let bare = create_map(&sb, "s1", "bare").await;
    let e = seg.measure(authed(&tok, request(&bare.name, "m_r"))).await.expect_err("bare");
    assert_eq!(e.code(), Code::FailedPrecondition);

    // Corrupt meshes: truncated body, indices out of range.
    let broken = create_map(&sb, "s1", "broken").await;
    let mut truncated = wall(2.0);
    truncated.truncate(truncated.len() - 5);
    upload(&sb, &broken.name, "mesh", "application/vnd.ply", truncated).await;
    let e = seg.measure(authed(&tok, request(&broken.name, "m_r"))).await.expect_err("truncated");
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(e.message().contains("is unusable") && e.message().contains("truncated"), "{}", e.message());
    let bad = create_map(&sb, "s1", "bad-index").await;
    upload(&sb, &bad.name, "mesh", "application/vnd.ply", ply(&[[0.0, 0.0, 1.0]; 3], &[[0, 1, 9]])).await;
    let e = seg.measure(authed(&tok, request(&bad.name, "m_r"))).await.expect_err("index");
    assert_eq!(e.code(), Code::FailedPrecondition);
    assert!(e.message().contains("out of range"), "{}", e.message());

    // Another site's map: refused before any download.
    site(&sb, "s2").await;
    let other = create_map(&sb, "s2", "wall").await;
    let e = seg.measure(authed(&tok, request(&other.name, "m_r"))).await.expect_err("site");
    assert_eq!(e.code(), Code::PermissionDenied);
    sb.stop().await;
}
