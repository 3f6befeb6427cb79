//! Maps, asset upload/download, anchors, panoramas and alignments.

mod common;

use common::*;
use futures::StreamExt;
use prost_types::FieldMask;
use sha2::{Digest, Sha256};
use sim_proto::v1 as pb;
use sim_proto::v1::upload_map_asset_request::Payload;
use tonic::Code;

fn upload_stream(
    meta: pb::MapAssetMetadata,
    data: &[u8],
    chunk: usize,
) -> impl futures::Stream<Item = pb::UploadMapAssetRequest> + Send + 'static {
    let mut msgs = vec![pb::UploadMapAssetRequest { payload: Some(Payload::Metadata(meta)) }];
    msgs.extend(data.chunks(chunk).map(|c| pb::UploadMapAssetRequest { payload: Some(Payload::Chunk(c.to_vec())) }));
    futures::stream::iter(msgs)
}

fn camera() -> pb::PinholeIntrinsics {
    pb::PinholeIntrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0, width: 640, height: 480, distortion: None }
}

async fn anchor(c: &mut Client, id: &str, t: [f64; 3]) -> pb::Anchor {
    c.create_anchor_record(pb::CreateAnchorRecordRequest {
        parent: "sites/s/maps/m".into(),
        anchor: Some(pb::Anchor {
            reference_pose: Some(pose("c_r", "m_r", t)),
            camera: Some(camera()),
            feature_type: pb::FeatureType::Orb as i32,
            keypoint_count: 3,
            features: vec![1, 2, 3, 4],
            global_descriptor: vec![0.5, 0.25],
            ..Default::default()
        }),
        anchor_id: id.into(),
        request_id: format!("anchor-{id}"),
    })
    .await
    .expect("anchor")
    .into_inner()
}

#[tokio::test]
async fn maps_assets_anchors_panoramas_alignments() {
    let h = Harness::start().await;
    let mut c = h.admin();
    site(&mut c, "s").await;
    let m = map(&mut c, "s", "m").await;
    assert_eq!((m.name.as_str(), m.frame.as_str(), m.version), ("sites/s/maps/m", "m_r", 1));
    assert_eq!(
        code(
            c.create_map(pb::CreateMapRequest {
                parent: "sites/s".into(),
                map: Some(pb::Map { frame: "m".into(), kind: 9, ..Default::default() }),
                ..Default::default()
            })
            .await
        ),
        Code::InvalidArgument
    );
    assert_eq!(
        code(
            c.create_map(pb::CreateMapRequest {
                parent: "sites/s".into(),
                map: Some(pb::Map::default()),
                ..Default::default()
            })
            .await
        ),
        Code::InvalidArgument
    );
    let mut m2 = m.clone();
    m2.bounds = Some(pb::Box3 { frame: "m_r".into(), min: Some(v3(-1.0, -2.0, -3.0)), max: Some(v3(1.0, 2.0, 3.0)) });
    let m2 = c
        .update_map(pb::UpdateMapRequest {
            map: Some(m2),
            update_mask: Some(FieldMask { paths: vec!["bounds".into()] }),
        })
        .await
        .expect("update map")
        .into_inner();
    assert_eq!(m2.bounds.as_ref().and_then(|b| b.max), Some(v3(1.0, 2.0, 3.0)));

    // Upload 2.5 MiB in 300 KiB chunks, download in 1 MiB chunks.
    let data: Vec<u8> = (0..(5 * 1024 * 1024 / 2)).map(|i: u32| (i.wrapping_mul(2_654_435_761) >> 24) as u8).collect();
    let sha = hex::encode(Sha256::digest(&data));
    let meta = pb::MapAssetMetadata {
        parent: "sites/s/maps/m".into(),
        asset_id: "cloud".into(),
        media_type: "application/vnd.ply".into(),
        size_bytes: data.len() as i64,
        sha256: sha.clone(),
        request_id: "up-1".into(),
    };
    let asset = c.upload_map_asset(upload_stream(meta.clone(), &data, 300 * 1024)).await.expect("upload").into_inner();
    assert_eq!(asset.name, "sites/s/maps/m/assets/cloud");
    assert_eq!((asset.size_bytes, asset.sha256.as_str()), (data.len() as i64, sha.as_str()));
    // Idempotent retry.
    let again = c.upload_map_asset(upload_stream(meta.clone(), &data, 1 << 20)).await.expect("retry").into_inner();
    assert_eq!(again, asset);
    let mut stream = c
        .download_map_asset(pb::DownloadMapAssetRequest { name: asset.name.clone() })
        .await
        .expect("download")
        .into_inner();
    let mut back = Vec::new();
    let mut chunks = 0;
    while let Some(msg) = stream.next().await {
        let msg = msg.expect("chunk");
        assert!(msg.chunk.len() <= 1 << 20);
        back.extend_from_slice(&msg.chunk);
        chunks += 1;
    }
    assert_eq!(chunks, 3);
    assert!(back == data, "downloaded bytes differ");
    let got = c.get_map(pb::GetMapRequest { name: m.name.clone() }).await.expect("get map").into_inner();
    assert_eq!(got.assets, vec![asset.clone()]);

    // Checksum and size mismatches are rejected and record nothing.
    let bad_sha = pb::MapAssetMetadata {
        asset_id: "bad".into(),
        request_id: String::new(),
        sha256: "0".repeat(64),
        ..meta.clone()
    };
    let s = c.upload_map_asset(upload_stream(bad_sha, &data, 1 << 20)).await.expect_err("checksum");
    assert_eq!(s.code(), Code::InvalidArgument);
    assert!(s.message().contains("sha256"), "{}", s.message());
    let bad_size = pb::MapAssetMetadata {
        asset_id: "bad".into(),
        request_id: String::new(),
        size_bytes: 10,
        sha256: String::new(),
        ..meta.clone()
    };
    assert_eq!(code(c.upload_map_asset(upload_stream(bad_size, &data, 1 << 20)).await), Code::InvalidArgument);
    assert_eq!(
        code(c.download_map_asset(pb::DownloadMapAssetRequest { name: "sites/s/maps/m/assets/bad".into() }).await),
        Code::NotFound
    );
    let no_meta = futures::stream::iter(vec![pb::UploadMapAssetRequest { payload: Some(Payload::Chunk(vec![1])) }]);
    assert_eq!(code(c.upload_map_asset(no_meta).await), Code::InvalidArgument);

    // Anchors: round trip, views, near-point filter, validation.
    let a1 = anchor(&mut c, "a1", [0.0, 0.0, 0.0]).await;
    assert_eq!(a1.features, vec![1, 2, 3, 4]);
    anchor(&mut c, "a2", [3.0, 4.0, 0.0]).await;
    anchor(&mut c, "a3", [0.0, 0.0, 20.0]).await;
    assert_eq!(anchor(&mut c, "a1", [0.0, 0.0, 0.0]).await, a1, "idempotent");
    let basic = c.get_anchor(pb::GetAnchorRequest { name: a1.name.clone(), view: 0 }).await.expect("get").into_inner();
    assert!(basic.features.is_empty() && basic.global_descriptor.is_empty());
    assert_eq!(basic.reference_pose, a1.reference_pose);
    let full = c
        .get_anchor(pb::GetAnchorRequest { name: a1.name.clone(), view: pb::AnchorView::Full as i32 })
        .await
        .expect("get")
        .into_inner();
    assert_eq!(full, a1);
    let near = c
        .list_anchors(pb::ListAnchorsRequest {
            parent: "sites/s/maps/m".into(),
            near: Some(v3(0.0, 0.0, 1.0)),
            radius_m: 5.5,
            ..Default::default()
        })
        .await
        .expect("near")
        .into_inner();
    assert_eq!(
        near.anchors.iter().map(|a| a.name.rsplit('/').next().unwrap_or_default()).collect::<Vec<_>>(),
        vec!["a1", "a2"]
    );
    let mut bad = pb::CreateAnchorRecordRequest {
        parent: "sites/s/maps/m".into(),
        anchor: Some(pb::Anchor {
            reference_pose: Some(pose("c_r", "m_r", [0.0; 3])),
            camera: Some(camera()),
            ..Default::default()
        }),
        ..Default::default()
    };
    if let Some(a) = bad.anchor.as_mut() {
        a.reference_pose = Some(pb::RigidTransform {
            rotation: Some(pb::Quaternion { w: 1.1, x: 0.0, y: 0.0, z: 0.0 }),
            ..pose("c_r", "m_r", [0.0; 3])
        });
    }
    let s = c.create_anchor_record(bad.clone()).await.expect_err("non-unit quaternion");
    assert_eq!(s.code(), Code::InvalidArgument);
    assert!(s.message().contains("reference_pose"), "{}", s.message());
    if let Some(a) = bad.anchor.as_mut() {
        a.reference_pose = Some(pose("c_r", "other", [0.0; 3]));
    }
    assert_eq!(code(c.create_anchor_record(bad.clone()).await), Code::InvalidArgument);
    if let Some(a) = bad.anchor.as_mut() {
        a.reference_pose = Some(pose("c_r", "m_r", [0.0; 3]));
        a.feature_type = 17;
    }
    assert_eq!(code(c.create_anchor_record(bad.clone()).await), Code::InvalidArgument);
    let mut moved = a1.clone();
    moved.reference_pose = Some(pose("c_r", "m_r", [100.0, 0.0, 0.0]));
    let moved = c
        .update_anchor(pb::UpdateAnchorRequest {
            anchor: Some(moved),
            update_mask: Some(FieldMask { paths: vec!["reference_pose".into()] }),
        })
        .await
        .expect("update anchor")
        .into_inner();
    assert_eq!((moved.version, moved.features.clone()), (2, vec![1, 2, 3, 4]));
    let near = c
        .list_anchors(pb::ListAnchorsRequest {
            parent: "sites/s/maps/m".into(),
            near: Some(v3(100.0, 0.0, 0.0)),
            radius_m: 1.0,
            ..Default::default()
        })
        .await
        .expect("near")
        .into_inner();
    assert_eq!(near.anchors.len(), 1);

    // Panoramas.
    let pano = c
        .create_panorama(pb::CreatePanoramaRequest {
            parent: "sites/s/maps/m".into(),
            panorama: Some(pb::Panorama {
                pose: Some(pose("c_pano", "m_r", [1.0, 1.0, 1.5])),
                camera: Some(pb::EquirectangularIntrinsics { width: 4096, height: 2048 }),
                image_asset: asset.name.clone(),
                inlier_count: 120,
                ..Default::default()
            }),
            panorama_id: "p1".into(),
            request_id: String::new(),
        })
        .await
        .expect("panorama")
        .into_inner();
    assert_eq!(
        c.get_panorama(pb::GetPanoramaRequest { name: pano.name.clone() }).await.expect("get").into_inner(),
        pano
    );
    let panos = c
        .list_panoramas(pb::ListPanoramasRequest { parent: "sites/s/maps/m".into(), ..Default::default() })
        .await
        .expect("list")
        .into_inner();
    assert_eq!(panos.panoramas, vec![pano.clone()]);
    c.delete_panorama(pb::DeletePanoramaRequest { name: pano.name.clone(), version: 0 })
        .await
        .expect("delete panorama");

    // Alignments and the "used anchor X" filter.
    let alignment = |id: &str, anchors: &[&str], device: &str| pb::CreateAlignmentRequest {
        parent: "sites/s".into(),
        alignment: Some(pb::Alignment {
            map: "sites/s/maps/m".into(),
            device_id: device.into(),
            transform: Some(pose("m_q", "m_r", [1.0, 2.0, 3.0])),
            query_local_pose: Some(pose("c_q", "m_q", [0.0, 0.0, 1.0])),
            observations: anchors
                .iter()
                .map(|a| pb::AnchorObservation {
                    anchor: format!("sites/s/maps/m/anchors/{a}"),
                    query_in_anchor: Some(pose("c_q", "c_r", [0.1, 0.0, 0.0])),
                    inlier_count: 50,
                })
                .collect(),
            inlier_count: 100,
            reprojection_rms_px: 1.25,
            ..Default::default()
        }),
        alignment_id: id.into(),
        request_id: String::new(),
    };
    let al1 = c.create_alignment(alignment("al1", &["a1", "a2"], "hololens-1")).await.expect("alignment").into_inner();
    assert_eq!(al1.observations.len(), 2);
    assert_eq!(al1.observations[1].anchor, "sites/s/maps/m/anchors/a2");
    c.create_alignment(alignment("al2", &["a3"], "hololens-2")).await.expect("alignment");
    assert_eq!(code(c.create_alignment(alignment("al3", &["missing"], "x")).await), Code::NotFound);
    assert_eq!(
        c.get_alignment(pb::GetAlignmentRequest { name: al1.name.clone() }).await.expect("get").into_inner(),
        al1
    );
    let used = c
        .list_alignments(pb::ListAlignmentsRequest {
            parent: "sites/s".into(),
            anchor: "sites/s/maps/m/anchors/a3".into(),
            ..Default::default()
        })
        .await
        .expect("list")
        .into_inner();
    assert_eq!(used.alignments.iter().map(|a| a.name.as_str()).collect::<Vec<_>>(), vec!["sites/s/alignments/al2"]);
    let by_device = c
        .list_alignments(pb::ListAlignmentsRequest {
            parent: "sites/s".into(),
            device_id: "hololens-1".into(),
            ..Default::default()
        })
        .await
        .expect("list")
        .into_inner();
    assert_eq!(by_device.alignments, vec![al1.clone()]);

    // Delete anchor with a stale version, then for real; map delete cascades.
    assert_eq!(
        code(c.delete_anchor(pb::DeleteAnchorRequest { name: "sites/s/maps/m/anchors/a2".into(), version: 5 }).await),
        Code::Aborted
    );
    c.delete_anchor(pb::DeleteAnchorRequest { name: "sites/s/maps/m/anchors/a2".into(), version: 1 })
        .await
        .expect("delete anchor");
    c.delete_map(pb::DeleteMapRequest { name: m.name.clone(), version: 0 }).await.expect("delete map");
    assert_eq!(code(c.get_anchor(pb::GetAnchorRequest { name: a1.name.clone(), view: 0 }).await), Code::NotFound);
    assert_eq!(code(c.get_alignment(pb::GetAlignmentRequest { name: al1.name.clone() }).await), Code::NotFound);
    assert_eq!(
        code(c.download_map_asset(pb::DownloadMapAssetRequest { name: asset.name.clone() }).await),
        Code::NotFound
    );

    h.stop().await;
}
