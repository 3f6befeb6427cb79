//! Health, reflection, UNIMPLEMENTED capabilities and bad input through the gateway.

#![allow(clippy::unwrap_used)] // test code: a panic is the failure report
use sim_proto::v1 as pb;
use sim_proto::v1::localization_service_client::LocalizationServiceClient;
use sim_proto::v1::segmentation_service_client::SegmentationServiceClient;
use sim_tests::*;
use tokio_stream::StreamExt;
use tonic::Code;
use tonic::transport::Channel;
use tonic_health::pb::HealthCheckRequest;
use tonic_health::pb::health_client::HealthClient;
use tonic_reflection::pb::v1::ServerReflectionRequest;
use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;

const API: [&str; 5] = [
    "sim.v1.MapStoreService",
    "sim.v1.LocalizationService",
    "sim.v1.SegmentationService",
    "sim.v1.SessionService",
    "sim.v1.AdminService",
];

async fn serving(ch: Channel, service: &str) -> bool {
    let mut h = HealthClient::new(ch);
    for _ in 0..60 {
        if let Ok(r) = h.check(HealthCheckRequest { service: service.into() }).await
            && r.into_inner().status == 1
        {
            return true;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    false
}

#[tokio::test]
async fn every_server_answers_health_and_the_gateway_reflects_every_service() {
    let sb = Sandbox::start().await;
    for s in API {
        assert!(serving(sb.channel.clone(), s).await, "gateway reports {s} serving");
    }
    let s = &sb.stack;
    for (addr, svc) in [
        (s.map_store_addr, API[0]),
        (s.localization_addr, API[1]),
        (s.segmentation_addr, API[2]),
        (s.session_addr, API[3]),
    ] {
        let ch = Channel::from_shared(format!("http://{addr}")).unwrap().connect().await.unwrap();
        assert!(serving(ch.clone(), svc).await, "{svc} serves at {addr}");
        assert!(serving(ch, "").await, "overall health at {addr}");
    }

    let mut refl = ServerReflectionClient::new(sb.channel.clone());
    let req = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut stream = refl.server_reflection_info(tokio_stream::iter(vec![req])).await.unwrap().into_inner();
    let resp = stream.next().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = resp.message_response else {
        panic!("unexpected {resp:?}")
    };
    let names: Vec<_> = list.service.iter().map(|s| s.name.as_str()).collect();
    for s in API.iter().chain(["grpc.health.v1.Health"].iter()) {
        assert!(names.contains(s), "reflection lists {s}: {names:?}");
    }
    sb.stop().await;
}

fn png_1x1() -> Vec<u8> {
    // A valid 1x1 grey PNG.
    vec![
        0x89, 0x50, 0x4E, 0x47, 0x0D, 0x0A, 0x1A, 0x0A, 0, 0, 0, 13, 0x49, 0x48, 0x44, 0x52, 0, 0, 0, 1, 0, 0, 0, 1, 8,
        0, 0, 0, 0, 0x3A, 0x7E, 0x9B, 0x55, 0, 0, 0, 10, 0x49, 0x44, 0x41, 0x54, 0x78, 0x9C, 0x63, 0x60, 0, 0, 0, 2, 0,
        1, 0x48, 0xAF, 0xA4, 0x71, 0, 0, 0, 0, 0x49, 0x45, 0x4E, 0x44, 0xAE, 0x42, 0x60, 0x82,
    ]
}

fn pose(w: f64) -> pb::RigidTransform {
    pb::RigidTransform {
        from_frame: "c_q".into(),
        to_frame: "m_q".into(),
        rotation: Some(pb::Quaternion { w, x: 0.0, y: 0.0, z: 0.0 }),
        translation: Some(v(0.0, 0.0, 0.0)),
    }
}

fn camera() -> pb::PinholeIntrinsics {
    pb::PinholeIntrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0, width: 640, height: 480, distortion: None }
}

fn localize(image: Vec<u8>, w: f64, map: &str) -> pb::LocalizeRequest {
    pb::LocalizeRequest {
        map: map.into(),
        device_id: "hl2".into(),
        image: Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: image }),
        camera: Some(camera()),
        local_pose: Some(pose(w)),
        ..Default::default()
    }
}

fn check<T: std::fmt::Debug>(r: Result<tonic::Response<T>, tonic::Status>, code: Code, needle: &str) {
    let err = r.unwrap_err();
    assert_eq!(err.code(), code, "{err:?}");
    assert!(err.message().contains(needle), "message {:?} should mention {needle:?}", err.message());
}

#[tokio::test]
async fn bad_input_gets_clear_statuses() {
    for mode in BACKEND_CALLS {
        bad_input(mode).await;
    }
}

/// The checks, with the gateway reaching its backends in `mode`.
async fn bad_input(mode: &str) {
    let sb = Sandbox::start_with(&["--max-message-bytes", "1048576", "--backend-calls", mode]).await;
    site(&sb, "s1").await;
    let mut ms = sb.map_store();
    let mut loc = LocalizationServiceClient::new(sb.channel.clone());
    // Malformed resource names.
    check(
        ms.get_site(authed(BOOTSTRAP, pb::GetSiteRequest { name: "site/s1".into() })).await,
        Code::InvalidArgument,
        "name",
    );
    check(
        ms.get_site(authed(BOOTSTRAP, pb::GetSiteRequest { name: "sites/S_1".into() })).await,
        Code::InvalidArgument,
        "S_1",
    );
    // Non-unit quaternion, NaN, empty image, unknown enum value.
    check(
        loc.localize(authed(BOOTSTRAP, localize(png_1x1(), 1.5, "sites/s1/maps/m"))).await,
        Code::InvalidArgument,
        "unit quaternion",
    );
    check(
        loc.localize(authed(BOOTSTRAP, localize(png_1x1(), f64::NAN, "sites/s1/maps/m"))).await,
        Code::InvalidArgument,
        "finite",
    );
    check(
        loc.localize(authed(BOOTSTRAP, localize(vec![], 1.0, "sites/s1/maps/m"))).await,
        Code::InvalidArgument,
        "empty",
    );
    let mut bad_enum = localize(png_1x1(), 1.0, "sites/s1/maps/m");
    bad_enum.feature_type = 42;
    check(loc.localize(authed(BOOTSTRAP, bad_enum)).await, Code::InvalidArgument, "42");
    let nan_site = pb::CreateAnnotationRequest {
        parent: "sites/s1/inspections/i".into(),
        annotation: Some(pb::Annotation {
            defect_type: pb::DefectType::Crack as i32,
            geometry: Some(pb::annotation::Geometry::Point(v(f64::NAN, 0.0, 0.0))),
            ..Default::default()
        }),
        annotation_id: String::new(),
        request_id: String::new(),
    };
    check(ms.create_annotation(authed(BOOTSTRAP, nan_site)).await, Code::InvalidArgument, "finite");
    // Over the 1 MiB message limit: RESOURCE_EXHAUSTED, through the gateway.
    check(
        loc.localize(authed(BOOTSTRAP, localize(vec![7u8; 2 << 20], 1.0, "sites/s1/maps/m"))).await,
        Code::ResourceExhausted,
        "too large",
    );
    sb.stop().await;
}

#[tokio::test]
async fn vision_rpcs_answer_for_real_through_the_gateway() {
    let sb = Sandbox::start().await;
    site(&sb, "s2").await;
    // Localize checks the image against its camera before any matching.
    let mut loc = LocalizationServiceClient::new(sb.channel.clone());
    let err = loc.localize(authed(BOOTSTRAP, localize(png_1x1(), 1.0, "sites/s2/maps/m"))).await.unwrap_err();
    assert_ne!(err.code(), Code::Unimplemented, "{err:?}");
    assert_ne!(err.code(), Code::Ok);
    // Segment runs the real default backend: a 1x1 image with one positive seed
    // is one region of one pixel.
    let mut seg = SegmentationServiceClient::new(sb.channel.clone());
    let req = pb::SegmentRequest {
        image: Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: png_1x1() }),
        seeds: vec![pb::Seed {
            label: pb::SeedLabel::Positive as i32,
            position: Some(pb::seed::Position::Pixel(pb::Point2 { x: 0.0, y: 0.0 })),
        }],
        ..Default::default()
    };
    let resp = seg.segment(authed(BOOTSTRAP, req)).await.unwrap().into_inner();
    assert_eq!(resp.regions.iter().map(|r| r.pixel_area).sum::<i64>(), 1);
    assert!(resp.mask.is_some_and(|m| !m.data.is_empty()));
    sb.stop().await;
}
