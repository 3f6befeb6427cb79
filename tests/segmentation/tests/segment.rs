//! The Segment RPC end to end: the server on port 0, principals signed by an
//! interceptor, synthetic images with pixel and 3D seeds, and typed errors.

use nalgebra::Isometry3;
use sim_client::Sign;
use sim_kit::CancellationToken;
use sim_kit::convert::rigid_to_pb;
use sim_kit::principal::{Principal, Role, Verifier};
use sim_proto::v1 as pb;
use sim_proto::v1::segmentation_service_client::SegmentationServiceClient;
use sim_segmentation::sim_segment::codec::decode_mask_png;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;
use tonic::{Code, Status};

const SECRET: &[u8] = b"segment-test-secret";
const W: u32 = 160;
const H: u32 = 120;

type Client = SegmentationServiceClient<InterceptedService<Channel, Sign>>;

async fn start(config: sim_segmentation::Config) -> (Client, CancellationToken) {
    let shutdown = CancellationToken::new();
    let (l, addr) = sim_kit::server::bind("127.0.0.1:0").await.expect("bind");
    tokio::spawn(sim_segmentation::build(&config, Verifier::new(SECRET.to_vec())).serve(l, shutdown.clone()));
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{addr}")).expect("url").connect_lazy();
    let p = Principal { subject: "tokens/t1".into(), role: Role::Inspector, sites: vec!["s1".into()], issued_at: 0 };
    let client =
        SegmentationServiceClient::with_interceptor(channel, Sign::new(p, SECRET)).max_decoding_message_size(64 << 20);
    (client, shutdown)
}

fn png(data: &[u8], w: u32, h: u32, color: png::ColorType) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(color);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().expect("png header");
        wr.write_image_data(data).expect("png data");
    }
    out
}

fn encoded(data: Vec<u8>) -> Option<pb::EncodedImage> {
    Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data })
}

fn in_disk(x: u32, y: u32) -> bool {
    let (dx, dy) = (x as f64 - 80.0, y as f64 - 60.0);
    dx * dx + dy * dy <= 30.0 * 30.0
}

/// A red disk (r = 30 px at (80, 60)) on a noisy grey background, as an RGB PNG.
fn disk_png() -> Vec<u8> {
    let mut s: u32 = 12345;
    let mut rgb = Vec::with_capacity((W * H * 3) as usize);
    for y in 0..H {
        for x in 0..W {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
            let n = ((s >> 16) % 21) as u8;
            let px = if in_disk(x, y) { [190 + n, 50 + n, 40 + n] } else { [90 + n, 95 + n, 100 + n] };
            rgb.extend_from_slice(&px);
        }
    }
    png(&rgb, W, H, png::ColorType::Rgb)
}

fn iou(mask: &sim_segment::Mask) -> f64 {
    let (mut i, mut u) = (0, 0);
    for y in 0..H {
        for x in 0..W {
            let (p, g) = (mask.get(x, y), in_disk(x, y));
            i += u32::from(p && g);
            u += u32::from(p || g);
        }
    }
    f64::from(i) / f64::from(u.max(1))
}

fn pixel_seed(x: f64, y: f64, positive: bool) -> pb::Seed {
    let label = if positive { pb::SeedLabel::Positive } else { pb::SeedLabel::Negative };
    pb::Seed { label: label as i32, position: Some(pb::seed::Position::Pixel(pb::Point2 { x, y })) }
}

fn point_seed(x: f64, y: f64, z: f64, positive: bool) -> pb::Seed {
    let label = if positive { pb::SeedLabel::Positive } else { pb::SeedLabel::Negative };
    pb::Seed { label: label as i32, position: Some(pb::seed::Position::Point(pb::Vector3 { x, y, z })) }
}

fn disk_request(seeds: Vec<pb::Seed>) -> pb::SegmentRequest {
    pb::SegmentRequest { image: encoded(disk_png()), seeds, ..Default::default() }
}

/// f = 100 px, the camera at (1, 0, 0) of "m_r" looking along +z: (1, 0, 2) is the disk centre.
fn projection(seed_frame_to_map: Option<pb::RigidTransform>) -> Option<pb::SeedProjection> {
    Some(pb::SeedProjection {
        camera: Some(pb::PinholeIntrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: 80.0,
            cy: 60.0,
            width: W,
            height: H,
            distortion: None,
        }),
        camera_pose: Some(rigid_to_pb("c_r", "m_r", &Isometry3::translation(1.0, 0.0, 0.0))),
        seed_frame_to_map,
    })
}

#[tokio::test]
async fn pixel_seeds_then_refinement() {
    let (mut c, stop) = start(sim_segmentation::Config::default()).await;
    let r = c
        .segment(disk_request(vec![pixel_seed(80.0, 60.0, true), pixel_seed(5.0, 5.0, false)]))
        .await
        .expect("segment")
        .into_inner();
    assert_eq!(r.backend, "geo-grabcut");
    let mask = decode_mask_png(&r.mask.as_ref().expect("mask").data).expect("mask png");
    assert!(iou(&mask) > 0.9, "IoU {}", iou(&mask));
    assert!(r.rejected_seeds.is_empty());
    assert_eq!(r.seed_pixels.len(), 2);
    assert!((0.0..=1.0).contains(&r.quality));
    let region = r.regions.first().expect("a region");
    let area = region.pixel_area as f64;
    assert!((area - std::f64::consts::PI * 900.0).abs() < 0.15 * 2827.0, "area {area}");
    assert!(region.exterior.as_ref().is_some_and(|e| e.points.len() >= 8));
    // Round 2: one more click, the previous mask, another backend, coarser boundary.
    let mut req =
        disk_request(vec![pixel_seed(80.0, 60.0, true), pixel_seed(5.0, 5.0, false), pixel_seed(100.0, 60.0, true)]);
    req.previous_mask = r.mask.clone();
    req.backend = "geo-grabcut-accurate".into();
    req.simplify_tolerance_px = 3.0;
    let r2 = c.segment(req).await.expect("round 2").into_inner();
    assert_eq!(r2.backend, "geo-grabcut-accurate");
    let mask2 = decode_mask_png(&r2.mask.as_ref().expect("mask").data).expect("mask png");
    assert!(iou(&mask2) > 0.9, "IoU {}", iou(&mask2));
    let n1 = region.exterior.as_ref().map_or(0, |e| e.points.len());
    let n2 = r2.regions[0].exterior.as_ref().map_or(0, |e| e.points.len());
    assert!(n2 <= n1, "tolerance 3 px gives no more points ({n2}) than 1 px ({n1})");
    stop.cancel();
}

#[tokio::test]
async fn three_d_seeds_and_the_hmci_alignment() {
    let (mut c, stop) = start(sim_segmentation::Config::default()).await;
    let mut req = disk_request(vec![
        point_seed(1.0, 0.0, 2.0, true),
        point_seed(1.0, 0.0, -2.0, true),
        point_seed(9.0, 0.0, 2.0, false),
    ]);
    req.projection = projection(None);
    let r = c.segment(req).await.expect("segment").into_inner();
    // OpenCV pixel (80, 60) is the centre of pixel (80, 60): Point2 (80.5, 60.5).
    assert_eq!(r.seed_pixels, vec![pb::Point2 { x: 80.5, y: 60.5 }]);
    let reasons: Vec<_> = r.rejected_seeds.iter().map(|s| (s.index, s.reason, s.pixel)).collect();
    assert_eq!(
        reasons,
        vec![
            (1, pb::SeedRejection::BehindCamera as i32, None),
            (2, pb::SeedRejection::OutsideImage as i32, Some(pb::Point2 { x: 480.5, y: 60.5 })),
        ]
    );
    let mask = decode_mask_png(&r.mask.as_ref().expect("mask").data).expect("mask png");
    assert!(iou(&mask) > 0.9, "IoU {}", iou(&mask));
    // HMCI: the seed is in the headset's map m_q; T_{m_q}^{m_r} moves it by +0.5 m in x.
    let align = rigid_to_pb("m_q", "m_r", &Isometry3::translation(0.5, 0.0, 0.0));
    let mut req = disk_request(vec![point_seed(0.5, 0.0, 2.0, true), point_seed(0.5, 0.5, 2.0, true)]);
    req.projection = projection(Some(align.clone()));
    let r = c.segment(req).await.expect("hmci").into_inner();
    assert_eq!(r.seed_pixels, vec![pb::Point2 { x: 80.5, y: 60.5 }, pb::Point2 { x: 80.5, y: 85.5 }]);
    // The alignment must end in the camera's map frame.
    let mut req = disk_request(vec![point_seed(0.5, 0.0, 2.0, true)]);
    req.projection = projection(Some(rigid_to_pb("m_q", "m_x", &Isometry3::identity())));
    let e = c.segment(req).await.expect_err("frame chain");
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("seed_frame_to_map"), "{}", e.message());
    // Only seed behind the camera: INVALID_ARGUMENT naming it.
    let mut req = disk_request(vec![point_seed(1.0, 0.0, -2.0, true)]);
    req.projection = projection(None);
    let e = c.segment(req).await.expect_err("behind");
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("seeds[0] behind the camera"), "{}", e.message());
    stop.cancel();
}

#[tokio::test]
async fn bad_input_is_typed() {
    let (mut c, stop) = start(sim_segmentation::Config { max_image_pixels: 100_000, ..Default::default() }).await;
    let code =
        |r: Result<tonic::Response<pb::SegmentResponse>, Status>| r.map(|_| Code::Ok).unwrap_or_else(|e| e.code());
    // Corrupt image: a PNG header with garbage after it.
    let mut bad = disk_png();
    bad.truncate(60);
    let mut req = disk_request(vec![pixel_seed(80.0, 60.0, true)]);
    req.image = encoded(bad);
    assert_eq!(code(c.segment(req).await), Code::InvalidArgument);
    let mut req = disk_request(vec![pixel_seed(80.0, 60.0, true)]);
    req.image = encoded(b"definitely not an image".to_vec());
    assert_eq!(code(c.segment(req).await), Code::InvalidArgument);
    // A previous mask of the wrong size.
    let mut req = disk_request(vec![pixel_seed(80.0, 60.0, true)]);
    req.previous_mask = encoded(png(&[0; 100], 10, 10, png::ColorType::Grayscale));
    let e = c.segment(req).await.expect_err("mask size");
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("mask is 10x10, the image is 160x120"), "{}", e.message());
    // No seeds; only negative seeds.
    assert_eq!(code(c.segment(disk_request(vec![])).await), Code::InvalidArgument);
    assert_eq!(code(c.segment(disk_request(vec![pixel_seed(80.0, 60.0, false)])).await), Code::InvalidArgument);
    // Out-of-range seeds are reported; if no positive is left the call fails naming them.
    let r = c
        .segment(disk_request(vec![pixel_seed(80.0, 60.0, true), pixel_seed(500.0, 5.0, false)]))
        .await
        .expect("one rejected")
        .into_inner();
    assert_eq!(r.rejected_seeds.len(), 1);
    assert_eq!((r.rejected_seeds[0].index, r.rejected_seeds[0].reason), (1, pb::SeedRejection::OutsideImage as i32));
    let e = c
        .segment(disk_request(vec![pixel_seed(-3.0, 60.0, true), pixel_seed(80.0, 60.0, false)]))
        .await
        .expect_err("none left");
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("seeds[0] outside the 160x120 image at (-3.0, 60.0)"), "{}", e.message());
    // Seeds outside the ROI.
    let mut req = disk_request(vec![pixel_seed(80.0, 60.0, true), pixel_seed(10.0, 10.0, true)]);
    req.region_of_interest = Some(pb::PixelRect { x: 40, y: 20, width: 80, height: 80 });
    let r = c.segment(req).await.expect("roi").into_inner();
    assert_eq!(r.rejected_seeds[0].reason, pb::SeedRejection::OutsideRegionOfInterest as i32);
    let mask = decode_mask_png(&r.mask.as_ref().expect("mask").data).expect("png");
    assert!(!mask.get(10, 10) && !mask.get(125, 60));
    // Unknown backend names the known ones; onnx without a manifest is a server precondition.
    let mut req = disk_request(vec![pixel_seed(80.0, 60.0, true)]);
    req.backend = "sam9000".into();
    let e = c.segment(req).await.expect_err("backend");
    assert_eq!(e.code(), Code::InvalidArgument);
    assert!(e.message().contains("geo-grabcut-accurate") && e.message().contains("superpixel"), "{}", e.message());
    let mut req = disk_request(vec![pixel_seed(80.0, 60.0, true)]);
    req.backend = "onnx".into();
    assert_eq!(code(c.segment(req).await), Code::FailedPrecondition);
    // Over the pixel budget (400x400 > 100 000): RESOURCE_EXHAUSTED before decoding.
    let mut req = disk_request(vec![pixel_seed(80.0, 60.0, true)]);
    req.image = encoded(png(&vec![0; 400 * 400], 400, 400, png::ColorType::Grayscale));
    let e = c.segment(req).await.expect_err("budget");
    assert_eq!(e.code(), Code::ResourceExhausted);
    assert!(e.message().contains("400x400"), "{}", e.message());
    stop.cancel();
}

#[tokio::test]
async fn huge_header_is_rejected_without_decoding() {
    let (mut c, stop) = start(sim_segmentation::Config::default()).await;
    // A PNG whose IHDR claims 60000 x 60000 (3.6 Gpx); the body is never read.
    let mut data = png(&[0; 4], 2, 2, png::ColorType::Grayscale);
    data[16..20].copy_from_slice(&60_000u32.to_be_bytes());
    data[20..24].copy_from_slice(&60_000u32.to_be_bytes());
    let mut req = disk_request(vec![pixel_seed(1.0, 1.0, true)]);
    req.image = encoded(data);
    let e = c.segment(req).await.expect_err("huge");
    assert_eq!(e.code(), Code::ResourceExhausted, "{}", e.message());
    stop.cancel();
}

#[tokio::test]
async fn one_pixel_image() {
    let (mut c, stop) = start(sim_segmentation::Config::default()).await;
    let req = pb::SegmentRequest {
        image: encoded(png(&[0, 0, 0], 1, 1, png::ColorType::Rgb)),
        seeds: vec![pixel_seed(0.0, 0.0, true)],
        ..Default::default()
    };
    let r = c.segment(req).await.expect("1x1 segments").into_inner();
    assert_eq!(r.backend, "geo-grabcut");
    assert_eq!(r.regions.iter().map(|g| g.pixel_area).collect::<Vec<_>>(), vec![1]);
    assert!(r.rejected_seeds.is_empty());
    stop.cancel();
}
