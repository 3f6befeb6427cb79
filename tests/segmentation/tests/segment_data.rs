//! Segment on a real GrabCut-benchmark image through gRPC (click protocol rounds).
//! Prints "skipped: no data" when the shared data (`sim_data::root`) has no
//! grabcut set, unless CI=true.

use sim_client::Sign;
use sim_kit::CancellationToken;
use sim_kit::principal::{Principal, Role, Verifier};
use sim_proto::v1 as pb;
use sim_proto::v1::segmentation_service_client::SegmentationServiceClient;
use sim_segment::codec;
use sim_segment::eval::{dataset_pairs, next_click};
use sim_segment::metrics::iou;

const SECRET: &[u8] = b"segment-data-secret";

#[tokio::test]
async fn grabcut_image_over_grpc() {
    let Some(dir) = sim_data::find("grabcut", "images").expect("data") else {
        println!("skipped: no data at {}", sim_data::root().join("grabcut").display());
        return;
    };
    let shutdown = CancellationToken::new();
    let (l, addr) = sim_kit::server::bind("127.0.0.1:0").await.expect("bind");
    let config = sim_segmentation::Config::default();
    tokio::spawn(sim_segmentation::build(&config, Verifier::new(SECRET.to_vec())).serve(l, shutdown.clone()));
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{addr}")).expect("url").connect_lazy();
    let p = Principal { subject: "tokens/t1".into(), role: Role::Inspector, sites: vec![], issued_at: 0 };
    let mut c =
        SegmentationServiceClient::with_interceptor(channel, Sign::new(p, SECRET)).max_decoding_message_size(64 << 20);

    let pairs = dataset_pairs(&dir).expect("pairs");
    let (name, image_path, mask_path) = pairs.first().expect("one image");
    let gt = sim_segment::cvutil::load_mask(mask_path).expect("mask");
    let bytes = std::fs::read(image_path).expect("image");
    let encoding = if bytes.starts_with(b"\x89PNG") { pb::ImageEncoding::Png } else { pb::ImageEncoding::Jpeg };
    let image = Some(pb::EncodedImage { encoding: encoding as i32, data: bytes });
    let (mut seeds, mut prev, mut prev_png) = (Vec::new(), None, None);
    let mut best = 0.0f64;
    for round in 1..=5 {
        let Some(s) = next_click(prev.as_ref(), &gt).expect("click") else { break };
        let label = if s.is_positive() { pb::SeedLabel::Positive } else { pb::SeedLabel::Negative };
        let pixel = pb::Point2 { x: f64::from(s.x), y: f64::from(s.y) };
        seeds.push(pb::Seed { label: label as i32, position: Some(pb::seed::Position::Pixel(pixel)) });
        let req = pb::SegmentRequest {
            image: image.clone(),
            seeds: seeds.clone(),
            previous_mask: prev_png.clone(),
            ..Default::default()
        };
        let r = c.segment(req).await.expect("segment").into_inner();
        let mask = codec::decode_mask_png(&r.mask.as_ref().expect("mask").data).expect("png");
        let v = iou(&mask, &gt);
        println!("{name} round {round}: IoU {v:.3}, {} regions, backend {}", r.regions.len(), r.backend);
        assert!(!r.regions.is_empty());
        best = best.max(v);
        prev = Some(mask);
        prev_png = r.mask;
    }
    assert!(best > 0.8, "best IoU {best}");
    shutdown.cancel();
}
