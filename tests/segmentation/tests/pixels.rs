//! One pixel convention (issue 16, stated in segmentation.proto): a `Point2` has
//! its origin at the top-left corner of the image, pixel (i, j) covers
//! [i, i+1) x [j, j+1) and its centre is (i + 0.5, j + 0.5). Sub-pixel seeds use
//! the pixel they fall in and are echoed as its centre; a 3D seed and the pixel
//! seed of the same point use the same pixel; region polygons run through the
//! centres of boundary pixels.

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

const SECRET: &[u8] = b"pixels-test-secret";
const W: u32 = 160;
const H: u32 = 120;

type Client = SegmentationServiceClient<InterceptedService<Channel, Sign>>;

async fn start() -> (Client, CancellationToken) {
    let shutdown = CancellationToken::new();
    let (l, addr) = sim_kit::server::bind("127.0.0.1:0").await.expect("bind");
    let config = sim_segmentation::Config::default();
    tokio::spawn(sim_segmentation::build(&config, Verifier::new(SECRET.to_vec())).serve(l, shutdown.clone()));
    let channel = tonic::transport::Endpoint::from_shared(format!("http://{addr}")).expect("url").connect_lazy();
    let p = Principal { subject: "tokens/t1".into(), role: Role::Inspector, sites: vec![], issued_at: 0 };
    (SegmentationServiceClient::with_interceptor(channel, Sign::new(p, SECRET)), shutdown)
}

/// A red 40x30 rectangle (columns 60..100, rows 45..75) on grey, RGB PNG.
fn rect_png() -> Vec<u8> {
    let mut rgb = Vec::with_capacity((W * H * 3) as usize);
    for y in 0..H {
        for x in 0..W {
            let inside = (60..100).contains(&x) && (45..75).contains(&y);
            rgb.extend_from_slice(&if inside { [200, 40, 30] } else { [100, 100, 100] });
        }
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, W, H);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header().expect("header").write_image_data(&rgb).expect("data");
    }
    out
}

fn request(seeds: Vec<pb::Seed>) -> pb::SegmentRequest {
    pb::SegmentRequest {
        image: Some(pb::EncodedImage { encoding: pb::ImageEncoding::Png as i32, data: rect_png() }),
        seeds,
        ..Default::default()
    }
}

fn pixel(x: f64, y: f64, positive: bool) -> pb::Seed {
    let label = if positive { pb::SeedLabel::Positive } else { pb::SeedLabel::Negative };
    pb::Seed { label: label as i32, position: Some(pb::seed::Position::Pixel(pb::Point2 { x, y })) }
}

fn p2(x: f64, y: f64) -> pb::Point2 {
    pb::Point2 { x, y }
}

#[tokio::test]
async fn sub_pixel_seeds_use_and_echo_the_pixel_they_fall_in() {
    let (mut c, stop) = start().await;
    let seeds =
        vec![pixel(80.5, 60.5, true), pixel(80.99, 60.01, true), pixel(5.5, 5.5, false), pixel(6.0, 6.0, false)];
    let r = c.segment(request(seeds)).await.expect("segment").into_inner();
    assert_eq!(r.seed_pixels, vec![p2(80.5, 60.5), p2(80.5, 60.5), p2(5.5, 5.5), p2(6.5, 6.5)]);
    // The last pixel of the image is (W - 0.5, H - 0.5); W itself is outside.
    let r = c.segment(request(vec![pixel(80.5, 60.5, true), pixel(160.0, 119.99, false)])).await.expect("edge");
    let r = r.into_inner();
    assert_eq!(r.rejected_seeds.len(), 1);
    assert_eq!(r.rejected_seeds[0].pixel, Some(p2(160.0, 119.99)));
    let r = c.segment(request(vec![pixel(80.5, 60.5, true), pixel(159.99, 119.99, false)])).await.expect("last");
    assert_eq!(r.into_inner().seed_pixels[1], p2(159.5, 119.5));
    stop.cancel();
}

#[tokio::test]
async fn a_three_d_seed_and_the_pixel_seed_of_its_point_use_one_pixel() {
    let (mut c, stop) = start().await;
    // OpenCV intrinsics (integer = pixel centre), the camera at (1, 0, 0) of "m" looking along +z.
    let (fx, cx, cy) = (100.0, 80.0, 60.0);
    let projection = pb::SeedProjection {
        camera: Some(pb::PinholeIntrinsics { fx, fy: fx, cx, cy, width: W, height: H, distortion: None }),
        camera_pose: Some(rigid_to_pb("c", "m", &Isometry3::translation(1.0, 0.0, 0.0))),
        seed_frame_to_map: None,
    };
    // Camera point (0.063, 0.044, 2): OpenCV pixel (83.15, 62.2), i.e. Point2 (83.65, 62.7), pixel (83, 62).
    let (xc, yc, z) = (0.063, 0.044, 2.0);
    let (u, v) = (cx + fx * xc / z + 0.5, cy + fx * yc / z + 0.5);
    let point = pb::Seed {
        label: pb::SeedLabel::Positive as i32,
        position: Some(pb::seed::Position::Point(pb::Vector3 { x: 1.0 + xc, y: yc, z })),
    };
    let mut req = request(vec![point, pixel(u, v, true)]);
    req.projection = Some(projection);
    let r = c.segment(req).await.expect("segment").into_inner();
    assert_eq!(r.seed_pixels, vec![p2(83.5, 62.5), p2(83.5, 62.5)], "3D seed vs pixel seed ({u}, {v})");
    stop.cancel();
}

#[tokio::test]
async fn region_polygons_run_through_boundary_pixel_centres() {
    let (mut c, stop) = start().await;
    let mut req = request(vec![pixel(80.5, 60.5, true), pixel(10.5, 10.5, false)]);
    req.simplify_tolerance_px = 0.01;
    let r = c.segment(req).await.expect("segment").into_inner();
    let mask = decode_mask_png(&r.mask.as_ref().expect("mask").data).expect("png");
    let ring = &r.regions.first().expect("region").exterior.as_ref().expect("exterior").points;
    let (mut min_col, mut max_col) = (u32::MAX, 0);
    for y in 0..H {
        for x in 0..W {
            if mask.get(x, y) {
                (min_col, max_col) = (min_col.min(x), max_col.max(x));
            }
        }
    }
    for p in ring {
        let (i, j) = (p.x - 0.5, p.y - 0.5);
        assert!(i.fract() == 0.0 && j.fract() == 0.0, "vertex {p:?} is not a pixel centre");
        assert!(mask.get(i as u32, j as u32), "vertex {p:?} is not on a mask pixel");
    }
    let xs = ring.iter().map(|p| p.x);
    assert_eq!(xs.clone().fold(f64::MAX, f64::min), f64::from(min_col) + 0.5);
    assert_eq!(xs.fold(f64::MIN, f64::max), f64::from(max_col) + 0.5);
    // The rectangle itself: columns 60..=99, rows 45..=74.
    assert_eq!((min_col, max_col), (60, 99));
    stop.cancel();
}
