//! Eq. 4.3 placement and the §4.3 recomputation after a loop closure.
#![allow(clippy::unwrap_used)]

use std::collections::HashMap;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use sim_geometry::{CamQuery, CamRef, MapQuery, MapRef, Transform};
use sim_localize::{AnchorObservation, recompute};

fn tf<A, B>(x: f64, y: f64, z: f64, r: f64, p: f64, yaw: f64) -> Transform<A, B> {
    Transform::from_isometry(Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yaw),
    ))
}

fn close<A, B>(a: &Transform<A, B>, b: &Transform<A, B>) -> bool {
    (a.to_matrix4() - b.to_matrix4()).abs().max() < 1e-9
}

#[test]
fn recompute_follows_the_moved_anchor_with_most_inliers() {
    let mq_from_mr: Transform<MapQuery, MapRef> = tf(2.0, -1.0, 0.3, 0.0, 0.1, 0.8);
    let a: Transform<MapRef, CamRef> = tf(1.0, 2.0, 0.0, 0.1, 0.0, 0.2);
    let b: Transform<MapRef, CamRef> = tf(-3.0, 0.5, 1.0, 0.0, 0.3, -0.4);
    let map_from_query: Transform<MapRef, CamQuery> = tf(0.5, 1.5, 0.2, 0.05, 0.1, 0.0);
    let local = mq_from_mr * map_from_query;
    let obs = |anchor: &str, pose: &Transform<MapRef, CamRef>, inliers| AnchorObservation {
        anchor: anchor.into(),
        query_in_anchor: pose.inverse() * map_from_query,
        inliers,
    };
    let observations = [obs("a", &a, 40), obs("b", &b, 90)];
    // Loop closure: b moves by 0.5 m; a is unchanged.
    let shift: Transform<MapRef, MapRef> = tf(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
    let poses: HashMap<String, Transform<MapRef, CamRef>> = [("a".into(), a), ("b".into(), shift * b)].into();
    let rc = recompute(&local, &observations, &poses).unwrap();
    // b has the most inliers: the device map follows b.
    assert_eq!(rc.anchor, "b");
    assert!(close(&rc.map_from_query, &(shift * map_from_query)));
    assert!(close(&rc.alignment, &(shift * mq_from_mr.inverse())));
    // Without b's pose, a decides and nothing moved.
    let only_a: HashMap<String, Transform<MapRef, CamRef>> = [("a".into(), a)].into();
    let rc = recompute(&local, &observations, &only_a).unwrap();
    assert_eq!(rc.anchor, "a");
    assert!(close(&rc.alignment, &mq_from_mr.inverse()));
    assert!(recompute(&local, &observations, &HashMap::new()).is_none());
}
