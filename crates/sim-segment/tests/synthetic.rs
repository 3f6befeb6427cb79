//! Synthetic-image tests: region backends, thin mode, errors, boundary extraction.

use nalgebra::Point2;
use sim_geometry::area::shoelace_area;
use sim_segment::boundary::extract_regions;
use sim_segment::eval::{EvalConfig, eval_image};
use sim_segment::geodesic::GeodesicSegmenter;
use sim_segment::grabcut::GrabCutSegmenter;
use sim_segment::metrics::iou;
use sim_segment::superpixel::SuperpixelSegmenter;
use sim_segment::thin::ThinSegmenter;
use sim_segment::{Image, Mask, Mode, Roi, Seed, SegmentError, SegmentInput, Segmenter, default_segmenter};

/// A red disk (radius 70) on a textured green/grey background, 320x240.
fn disk_scene() -> (Image, Mask) {
    let (w, h) = (320u32, 240u32);
    let mut img = Vec::with_capacity((w * h * 3) as usize);
    let mut gt = Vec::with_capacity((w * h) as usize);
    let mut s: u32 = 12345;
    for y in 0..h {
        for x in 0..w {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
            let n = ((s >> 16) % 31) as i32 - 15;
            let inside = (x as f32 - 170.0).powi(2) + (y as f32 - 120.0).powi(2) <= 70.0f32.powi(2);
            let tex = if ((x / 8) + (y / 8)) % 2 == 0 { 20 } else { -20 };
            let (b, g, r) = if inside { (40 + n, 40 + n, 200 + n) } else { (90 + tex + n, 140 + tex + n, 90 + n) };
            img.extend([b.clamp(0, 255) as u8, g.clamp(0, 255) as u8, r.clamp(0, 255) as u8]);
            gt.push(u8::from(inside));
        }
    }
    (Image::from_bgr(w, h, img).expect("image"), Mask::from_bytes(w, h, gt).expect("mask"))
}

fn protocol_iou(seg: &dyn Segmenter, clicks: usize) -> f64 {
    let (img, gt) = disk_scene();
    let cfg = EvalConfig { max_clicks: clicks, stop_iou: 1.1, ..EvalConfig::default() };
    let r = eval_image("disk", &img, &gt, seg, &cfg).expect("eval");
    *r.ious.last().expect("some clicks")
}

#[test]
fn default_backend_segments_disk() {
    let v = protocol_iou(&default_segmenter(), 3);
    assert!(v > 0.95, "IoU {v}");
}

#[test]
fn grabcut_plain_segments_disk() {
    let v = protocol_iou(&GrabCutSegmenter::plain(), 5);
    assert!(v > 0.95, "IoU {v}");
}

#[test]
fn geodesic_segments_disk() {
    // Pure geodesic labelling leaks along the checkerboard texture; it is the weakest backend
    // (see crate docs for grabcut numbers) and mainly serves as GrabCut's initialisation.
    let v = protocol_iou(&GeodesicSegmenter::default(), 5);
    assert!(v > 0.75, "IoU {v}");
}

#[test]
fn superpixel_segments_disk() {
    // Superpixel voting is a weak baseline on textured backgrounds; check it is sane.
    let v = protocol_iou(&SuperpixelSegmenter::default(), 5);
    assert!(v > 0.5, "IoU {v}");
}

#[test]
fn roi_clips_output() {
    let (img, _) = disk_scene();
    let seeds = [Seed::pos(150, 120)];
    let roi = Roi { x: 100, y: 50, width: 70, height: 140 };
    let out = default_segmenter()
        .segment(&SegmentInput { roi: Some(roi), ..SegmentInput::new(&img, &seeds) })
        .expect("segment");
    for y in 0..img.height() {
        for x in 0..img.width() {
            if out.mask.get(x, y) {
                assert!(roi.contains(x, y), "({x},{y}) outside ROI");
            }
        }
    }
    assert!(out.mask.area() > 3000);
}

/// A dark 3-px diagonal-ish line on a noisy bright background, plus a disconnected dark line.
fn line_scene() -> (Image, Mask) {
    let (w, h) = (200u32, 160u32);
    let mut img = Vec::new();
    let mut gt = Vec::new();
    let mut s: u32 = 7;
    for y in 0..h {
        for x in 0..w {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
            let n = ((s >> 16) % 21) as i32 - 10;
            let yl = 30.0 + 0.5 * x as f32;
            let on = (y as f32 - yl).abs() <= 1.0 && (20..180).contains(&x);
            let other = (x as i32 - 170).abs() <= 1 && y < 40;
            let v = if on || other { 60 + n } else { 180 + n };
            let v = v.clamp(0, 255) as u8;
            img.extend([v, v, v]);
            gt.push(u8::from(on));
        }
    }
    (Image::from_bgr(w, h, img).expect("image"), Mask::from_bytes(w, h, gt).expect("mask"))
}

#[test]
fn thin_mode_finds_line() {
    let (img, gt) = line_scene();
    let seeds = [Seed::pos(100, 80)];
    let seg = default_segmenter();
    let out =
        seg.segment(&SegmentInput { mode: Mode::ThinStructure, ..SegmentInput::new(&img, &seeds) }).expect("thin");
    let f = sim_segment::metrics::boundary_f(&out.mask, &gt, 2.0);
    let v = iou(&out.mask, &gt);
    assert!(f > 0.9 && v > 0.3, "BF {f} IoU {v}");
    // The disconnected line is not reached.
    assert!(!(0..40).any(|y| out.mask.get(170, y)));
}

#[test]
fn thin_mode_negative_seed_cuts() {
    let (img, _) = line_scene();
    let seeds = [Seed::pos(40, 50), Seed::neg(140, 100)];
    let out = ThinSegmenter::default()
        .segment(&SegmentInput { mode: Mode::ThinStructure, ..SegmentInput::new(&img, &seeds) })
        .expect("thin");
    assert!(out.mask.get(40, 50) || out.mask.area() > 20);
    assert!(!out.mask.get(170, 115), "far side of the negative seed must be cut");
}

#[test]
fn input_errors_are_typed() {
    let (img, _) = disk_scene();
    let seg = default_segmenter();
    let run = |seeds: &[Seed], prev: Option<&Mask>, roi: Option<Roi>| {
        seg.segment(&SegmentInput { prev_mask: prev, roi, ..SegmentInput::new(&img, seeds) })
    };
    assert!(matches!(run(&[], None, None), Err(SegmentError::NoSeeds)));
    assert!(matches!(run(&[Seed::neg(5, 5)], None, None), Err(SegmentError::NoPositiveSeed)));
    assert!(matches!(run(&[Seed::pos(320, 5)], None, None), Err(SegmentError::SeedOutOfRange { .. })));
    let small = Mask::zeros(10, 10);
    assert!(matches!(run(&[Seed::pos(5, 5)], Some(&small), None), Err(SegmentError::MaskSize { .. })));
    let bad_roi = Roi { x: 300, y: 0, width: 50, height: 10 };
    assert!(matches!(run(&[Seed::pos(5, 5)], None, Some(bad_roi)), Err(SegmentError::BadRoi(_))));
    assert!(matches!(Image::from_bgr(0, 10, vec![]), Err(SegmentError::BadImage(_))));
    assert!(matches!(Image::from_bgr(2, 2, vec![0; 5]), Err(SegmentError::BadImage(_))));
    let img2 = Image::from_bgr(10, 10, vec![0; 300]).expect("img");
    let seeds = [Seed::pos(1, 1)];
    let r = sim_segment::validate::validate(&SegmentInput::new(&img2, &seeds), 50);
    assert!(matches!(r, Err(SegmentError::TooLarge { pixels: 100, budget: 50 })));
}

#[test]
fn boundary_with_holes() {
    // 60x60 square with a 20x20 hole, plus a separate 10x10 blob.
    let (w, h) = (100u32, 80u32);
    let mut d = vec![0u8; (w * h) as usize];
    for y in 10..70 {
        for x in 10..70 {
            let hole = (30..50).contains(&x) && (30..50).contains(&y);
            d[(y * w + x) as usize] = u8::from(!hole);
        }
    }
    for y in 20..30 {
        for x in 80..90 {
            d[(y * w + x) as usize] = 1;
        }
    }
    let m = Mask::from_bytes(w, h, d).expect("mask");
    let regions = extract_regions(&m, 1.0).expect("contours");
    assert_eq!(regions.len(), 2);
    assert_eq!(regions[0].pixel_area, 60 * 60 - 20 * 20);
    assert_eq!(regions[0].holes.len(), 1);
    assert_eq!(regions[0].exterior.len(), 4, "square simplifies to 4 corners: {:?}", regions[0].exterior);
    assert_eq!(regions[1].pixel_area, 100);
    assert!(regions[1].holes.is_empty());
    let polygon_area =
        |p: &[(f64, f64)]| shoelace_area(&p.iter().map(|&(x, y)| Point2::new(x, y)).collect::<Vec<_>>()).abs();
    let outer = polygon_area(&regions[0].exterior);
    assert!((outer - 59.0 * 59.0).abs() < 1.0, "{outer}");
    // Hole polygon traces the background pixels' neighbours: about 21x21.
    let hole = polygon_area(&regions[0].holes[0]);
    assert!((hole - 21.0 * 21.0).abs() < 45.0, "{hole}");
    let full = extract_regions(&m, 0.0).expect("contours");
    assert!(full[0].exterior.len() > 200);
}

#[test]
fn mask_from_255_and_hash_stable() {
    let m = Mask::from_bytes(2, 1, vec![0, 255]).expect("mask");
    assert_eq!(m.data(), &[0, 1]);
    let (a, _) = disk_scene();
    let (b, _) = disk_scene();
    assert_eq!(a.content_hash(), b.content_hash());
}

/// A 640x480 version of the disk scene (radius 140), so that the 256 px working
/// copy loses boundary precision that refinement can recover.
fn big_disk_scene() -> (Image, Mask) {
    let (w, h) = (640u32, 480u32);
    let (small, _) = disk_scene();
    let mut img = Vec::with_capacity((w * h * 3) as usize);
    let mut gt = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let inside = (x as f32 - 340.0).powi(2) + (y as f32 - 240.0).powi(2) <= 140.0f32.powi(2);
            let [b, g, r] = small.px((x / 2) as usize, (y / 2) as usize);
            let (b, g, r) = if inside {
                (40, 40, r.max(180))
            } else if r > 150 {
                (90, 140, 90)
            } else {
                (b, g, r)
            };
            img.extend([b, g, r]);
            gt.push(u8::from(inside));
        }
    }
    (Image::from_bgr(w, h, img).expect("image"), Mask::from_bytes(w, h, gt).expect("mask"))
}

#[test]
fn band_refinement_and_model_reuse_keep_or_improve_the_boundary() {
    use sim_segment::grabcut::GrabCutConfig;
    let (img, gt) = big_disk_scene();
    let run = |cfg: GrabCutConfig| {
        let seg = GrabCutSegmenter::new("t", cfg);
        let cfg = EvalConfig { max_clicks: 3, stop_iou: 1.1, ..EvalConfig::default() };
        let r = eval_image("big-disk", &img, &gt, &seg, &cfg).expect("eval");
        (*r.ious.last().expect("clicks"), *r.bfs.last().expect("clicks"))
    };
    let coarse = run(GrabCutConfig { reuse_models: false, refine_side: 0, ..GrabCutConfig::default() });
    let reused = run(GrabCutConfig { refine_side: 0, ..GrabCutConfig::default() });
    let refined = run(GrabCutConfig { refine_side: 640, ..GrabCutConfig::default() });
    assert!(coarse.0 > 0.95 && reused.0 > 0.95, "coarse {coarse:?} reused {reused:?}");
    // Full-resolution band refinement snaps the boundary to the disk's edge.
    assert!(refined.0 >= coarse.0 - 0.002 && refined.1 > 0.9, "refined {refined:?} vs coarse {coarse:?}");
}
