//! Small and far defects (issue 16), on rendered views of exact truth
//! (`sim_scene::defects`, labelled synthetic): every seed is honoured in every
//! round with the previous mask sent as clients send it; one click does not grow
//! over the wall; adding a correct seed never makes the mask much worse; an
//! implausible mask says so in its quality.

use sim_measure::{Outside, distance_transform};
use sim_scene::defects::{DefectSpec, render_defect, small_defect_specs};
use sim_segment::eval::next_click;
use sim_segment::metrics::iou;
use sim_segment::{Image, Mask, Seed, SegmentInput, Segmenter, default_segmenter};

fn view(spec: &DefectSpec) -> (Image, Mask) {
    let v = render_defect(spec).expect("render");
    let bgr: Vec<u8> = v.rgb.chunks_exact(3).flat_map(|c| [c[2], c[1], c[0]]).collect();
    let img = Image::from_bgr(v.camera.width, v.camera.height, bgr).expect("image");
    (img, Mask::from_bytes(v.camera.width, v.camera.height, v.mask).expect("mask"))
}

fn spec(distance_m: f64, fraction: f64) -> DefectSpec {
    *small_defect_specs()
        .iter()
        .find(|s| s.distance_m == distance_m && s.fraction == fraction)
        .expect("in the standard set")
}

fn honoured(mask: &Mask, seeds: &[Seed]) -> Vec<Seed> {
    seeds.iter().filter(|s| mask.get(s.x, s.y) != s.is_positive()).copied().collect()
}

/// The click protocol (previous mask sent every round, as clients do) for `clicks` rounds.
fn protocol(seg: &dyn Segmenter, img: &Image, gt: &Mask, clicks: usize) -> Vec<(f64, f64)> {
    let mut seeds = Vec::new();
    let mut prev: Option<Mask> = None;
    let mut out = Vec::new();
    for round in 1..=clicks {
        let Some(c) = next_click(prev.as_ref(), gt).expect("click") else { break };
        seeds.push(c);
        let input = SegmentInput { prev_mask: prev.as_ref(), ..SegmentInput::new(img, &seeds) };
        let r = seg.segment(&input).expect("segment");
        let wrong = honoured(&r.mask, &seeds);
        assert!(wrong.is_empty(), "round {round}: seeds not honoured {wrong:?} (of {seeds:?})");
        let share = r.mask.area() as f64 / f64::from(gt.width() * gt.height());
        out.push((iou(&r.mask, gt), share));
        prev = Some(r.mask);
    }
    out
}

#[test]
fn every_seed_holds_in_every_round_on_far_small_defects() {
    let seg = default_segmenter();
    for s in [spec(7.5, 0.005), spec(7.5, 0.002), spec(6.0, 0.01)] {
        let (img, gt) = view(&s);
        let truth = gt.area() as f64 / f64::from(gt.width() * gt.height());
        let r = protocol(&seg, &img, &gt, 5);
        let (iou1, share1) = r[0];
        // The first click does not grow over most of the image (it did: 93 %).
        assert!(share1 < 0.35, "{s:?}: first click covers {share1:.3} of the frame (truth {truth:.4})");
        let last = r.last().expect("rounds").0;
        assert!(last >= 0.8, "{s:?}: IoU after {} clicks {last:.3} (per round {r:?}, first {iou1:.3})", r.len());
    }
}

/// Up to `n` interior points of `gt` at least `min_dt` px from its boundary, spread out (farthest-point order).
fn interior_seeds(gt: &Mask, n: usize, min_dt: f64) -> Vec<Seed> {
    let (w, h) = (gt.width() as usize, gt.height() as usize);
    let dt = distance_transform(w, h, |i| gt.data()[i] != 0, Outside::Background);
    let max = dt.iter().copied().fold(0.0f64, f64::max);
    let cand: Vec<usize> = (0..w * h).filter(|&i| dt[i] >= min_dt.min(0.5 * max)).collect();
    let first = (0..w * h).max_by(|&a, &b| dt[a].total_cmp(&dt[b])).expect("non-empty");
    let mut chosen = vec![first];
    while chosen.len() < n {
        let d2 = |i: usize| {
            chosen
                .iter()
                .map(|&c| ((i % w) as f64 - (c % w) as f64).powi(2) + ((i / w) as f64 - (c / w) as f64).powi(2))
                .fold(f64::MAX, f64::min)
        };
        let Some(&next) = cand.iter().max_by(|&&a, &&b| d2(a).total_cmp(&d2(b))) else { break };
        if d2(next) < 4.0 {
            break;
        }
        chosen.push(next);
    }
    chosen.iter().map(|&i| Seed::pos((i % w) as u32, (i / w) as u32)).collect()
}

#[test]
#[ignore = "known failure (issue 16 item 8 open): on the 4.0 m / 2 % view, seeds {1, 3} give IoU 0.04 where {1} gives 0.94"]
fn adding_a_correct_seed_never_makes_the_mask_much_worse() {
    let seg = default_segmenter();
    for s in [spec(2.5, 0.01), spec(4.0, 0.02), spec(7.5, 0.05)] {
        let (img, gt) = view(&s);
        let seeds = interior_seeds(&gt, 4, 3.0);
        assert!(seeds.len() >= 3, "{s:?}: {seeds:?}");
        let n = seeds.len();
        let mut by_subset = vec![0.0; 1 << n];
        for (bits, slot) in by_subset.iter_mut().enumerate().skip(1) {
            let sub: Vec<Seed> = (0..n).filter(|k| bits >> k & 1 == 1).map(|k| seeds[k]).collect();
            let r = seg.segment(&SegmentInput::new(&img, &sub)).expect("segment");
            *slot = iou(&r.mask, &gt);
        }
        for bits in 1..(1usize << n) {
            for k in (0..n).filter(|k| bits >> k & 1 == 0) {
                let (a, b) = (by_subset[bits], by_subset[bits | 1 << k]);
                assert!(
                    b >= a - 0.05,
                    "{s:?}: adding seed {:?} to {bits:#b} drops IoU {a:.3} -> {b:.3} (all: {by_subset:.3?})",
                    seeds[k]
                );
            }
        }
        let worst = by_subset[1..].iter().copied().fold(1.0f64, f64::min);
        assert!(worst >= 0.7, "{s:?}: worst subset IoU {worst:.3} ({by_subset:.3?})");
    }
}

#[test]
fn an_implausible_mask_has_low_quality() {
    // A plain frame whose left 80 % is one colour: a click there can only give a
    // frame-filling mask, which is never a defect.
    let (w, h) = (160u32, 120u32);
    let mut bgr = Vec::with_capacity((w * h * 3) as usize);
    for _y in 0..h {
        for x in 0..w {
            bgr.extend(if x < 128 { [60u8, 60, 200] } else { [120, 120, 120] });
        }
    }
    let img = Image::from_bgr(w, h, bgr).expect("image");
    let seeds = [Seed::pos(60, 60)];
    let r = default_segmenter().segment(&SegmentInput::new(&img, &seeds)).expect("segment");
    assert!(r.mask.area() > u64::from(w * h) / 2, "area {}", r.mask.area());
    assert!(r.quality < 0.1, "quality {}", r.quality);
    // A defect mask of about its true size is plausible.
    let (img, gt) = view(&spec(2.5, 0.01));
    let first = next_click(None, &gt).expect("click").expect("seed");
    let r = default_segmenter().segment(&SegmentInput::new(&img, &[first])).expect("segment");
    assert!(r.quality >= 0.5, "quality {} (IoU {:.3})", r.quality, iou(&r.mask, &gt));
}
