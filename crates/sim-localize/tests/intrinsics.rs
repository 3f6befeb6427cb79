//! Wrong intrinsics do not give confident wrong poses (issue 16 item 1): on
//! rendered bridge queries sent with the focal length off by -50 % .. 2x,
//! no answer is LOCALIZED more than 50 cm off; with the right focal length
//! every query is LOCALIZED, checked, and not refused.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use sim_geometry::Transform;
use sim_localize::{Failure, SolveOptions, solve};

#[test]
fn a_wrong_focal_length_is_refused_not_localized_far_off() {
    let cam = camera(512, 384, 60.0);
    let poses = orbit();
    let anchors = vec![anchor_at(0, &cam), anchor_at(2, &cam), anchor_at(4, &cam)];
    let (mut refused, mut wrong) = (0, 0);
    for (qi, i) in [1usize, 3].into_iter().enumerate() {
        let f = render(&cam, &poses[i], 0.0, 40 + qi as u64);
        for k in [1.0, 0.8, 1.2, 0.5, 1.5, 2.0] {
            let given = sim_geometry::PinholeCamera { fx: cam.fx * k, fy: cam.fy * k, ..cam };
            let view = engine().pinhole_view(ORB, "query", &image(&f), &given, Transform::identity()).unwrap();
            let sol = solve(&[view], &anchors, &SolveOptions::default()).unwrap();
            let err = sol.rig_from_map.map(|t| cm(t.inverse().isometry(), &poses[i]).0);
            let fc = sol.focal.unwrap();
            println!(
                "query {i} fx x{k}: {:?} conf {:.1}, fx {:.0} -> {:.0} ± {:.1} px, err {:?} cm: {}",
                sol.failure, sol.confidence, fc.given_px, fc.estimated_px, fc.sd_px, err, sol.message
            );
            if k == 1.0 {
                assert!(sol.localized(), "{}", sol.message);
                assert!(fc.observable && !fc.mismatch && sol.confidence == 1.0, "{fc:?}");
                assert!(err.unwrap() < 2.0);
                assert!((fc.estimated_px / cam.fx - 1.0).abs() < 0.05, "{fc:?}");
                continue;
            }
            if sol.localized() && err.unwrap() > 50.0 {
                wrong += 1;
            }
            if sol.failure == Some(Failure::IntrinsicsMismatch) {
                refused += 1;
                assert!(sol.message.contains("focal length"), "{}", sol.message);
                assert!((fc.estimated_px / cam.fx - 1.0).abs() < 0.1, "{fc:?}");
            }
        }
    }
    println!("wrong focal: {refused} of 10 refused as INTRINSICS_MISMATCH, {wrong} LOCALIZED > 50 cm off");
    assert_eq!(wrong, 0);
    assert!(refused >= 8, "{refused}");
}
