//! Anchors, SSL, rigs and panoramas on rendered scenes with exact ground truth.
#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use sim_geometry::camera::Equirectangular;
use sim_geometry::{CamQuery, MapQuery, Transform};
use sim_localize::{CandidateAnchor, PosedImage, SolveOptions, solve};
use sim_scene::{RenderOptions, render_equirect};

#[test]
fn ssl_rgbd_anchor_localizes_a_nearby_query_within_2cm() {
    let cam = camera(512, 384, 60.0);
    let poses = orbit();
    let a = anchor_at(0, &cam);
    let q = render(&cam, &poses[1], 0.0, 99);
    let sol = solve(&[ssl_view(&cam, &q)], &[a], &SolveOptions::default()).unwrap();
    assert!(sol.localized(), "{}", sol.message);
    let est = *sol.rig_from_map.unwrap().inverse().isometry();
    let (dt, dr) = cm(&est, &poses[1]);
    let fid = fiducial_error_cm(&est, &poses[1]);
    println!(
        "SSL: {} matches {} inliers, err {dt:.2} cm {dr:.3} deg, fiducial corners {fid:.2} cm",
        sol.matches, sol.inliers
    );
    assert!(dt < 2.0 && dr < 1.0, "{dt} cm {dr} deg");
    // Eq. 4.3 with a device map: the alignment maps the device map onto the reference map.
    let local: Transform<MapQuery, CamQuery> = Transform::from_isometry(Isometry3::from_parts(
        Translation3::new(1.0, -2.0, 0.5),
        UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
    ));
    let place = sol.place(&Transform::identity(), Some(&local)).unwrap();
    assert_eq!(place.map_frame, "m_r");
    let t = place.alignment.unwrap();
    assert!(((t * local).isometry() * poses[1].inverse()).translation.vector.norm() < 0.02);
    // The observation of the anchor: the query in the anchor's camera.
    let obs = sol.observations(&place.map_from_query);
    assert_eq!((obs.len(), obs[0].anchor.as_str(), obs[0].inliers), (1, "a0", sol.inliers));
    let q_in_a = poses[0].inverse() * poses[1];
    assert!(cm(obs[0].query_in_anchor.isometry(), &q_in_a).0 < 2.0);
}

#[test]
fn posed_images_anchor_triangulates_and_localizes() {
    let cam = camera(512, 384, 60.0);
    let poses = orbit();
    let posed = |i: usize| PosedImage {
        image: image(&render(&cam, &poses[i], 0.0, i as u64)),
        camera: cam,
        pose: reference(&poses[i]),
    };
    let built = engine().posed_anchor(ORB, "posed_images.images", &[posed(0), posed(2)]).unwrap();
    println!("triangulated anchor: {} points", built.features.points.len());
    let a = CandidateAnchor::from_built("t0", built, reference(&poses[0]));
    let q = render(&cam, &poses[1], 0.0, 7);
    let sol = solve(&[ssl_view(&cam, &q)], &[a], &SolveOptions::default()).unwrap();
    assert!(sol.localized(), "{}", sol.message);
    let (dt, dr) = cm(sol.rig_from_map.unwrap().inverse().isometry(), &poses[1]);
    println!("posed-anchor SSL: err {dt:.2} cm {dr:.3} deg");
    assert!(dt < 3.0 && dr < 1.0, "{dt} cm {dr} deg");
}

#[test]
fn rig_of_three_cameras_solves_when_one_sees_nothing_of_the_anchors() {
    let cam = camera(512, 384, 60.0);
    let poses = orbit();
    let a = anchor_at(0, &cam);
    // Device map m_q: an arbitrary rigid offset from the reference map.
    let mq_from_mr =
        Isometry3::from_parts(Translation3::new(3.0, 1.0, -0.5), UnitQuaternion::from_euler_angles(0.05, -0.1, 0.7));
    let cams = [poses[1], turned(&poses[1], 15.0, 0.0), turned(&poses[1], 100.0, 0.0)];
    let views: Vec<_> = cams
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let f = render(&cam, c, 0.0, 50 + i as u64);
            engine().pinhole_view(ORB, "rig", &image(&f), &cam, Transform::from_isometry(mq_from_mr * c)).unwrap()
        })
        .collect();
    let sol = solve(&views, &[a], &SolveOptions::default()).unwrap();
    assert!(sol.localized(), "{}", sol.message);
    let rig_from_map = *sol.rig_from_map.unwrap().isometry();
    let (dt, dr) = cm(&rig_from_map, &mq_from_mr);
    let est_q0 = rig_from_map.inverse() * (mq_from_mr * cams[0]);
    println!(
        "rig MSL: {} inliers, alignment err {dt:.2} cm {dr:.3} deg, fiducial {:.2} cm",
        sol.inliers,
        fiducial_error_cm(&est_q0, &cams[0])
    );
    assert!(dt < 3.0 && dr < 1.0, "{dt} cm {dr} deg");
    // Placed through camera 0, Eq. 4.3 gives the same alignment back.
    let local0: Transform<MapQuery, CamQuery> = Transform::from_isometry(mq_from_mr * cams[0]);
    let place = sol.place(&Transform::from_isometry(*local0.isometry()), Some(&local0)).unwrap();
    assert!(cm(place.alignment.unwrap().isometry(), &rig_from_map.inverse()).0 < 1e-9);
}

#[test]
fn anchors_are_added_only_while_the_pose_is_not_confident() {
    let cam = camera(512, 384, 60.0);
    let poses = orbit();
    let anchors = vec![anchor_at(0, &cam), anchor_at(2, &cam), anchor_at(4, &cam)];
    let views = [ssl_view(&cam, &render(&cam, &poses[1], 0.0, 11))];
    let one = solve(&views, &anchors, &SolveOptions::default()).unwrap();
    let all = solve(&views, &anchors, &SolveOptions { confident_inliers: usize::MAX, ..Default::default() }).unwrap();
    println!(
        "adaptive: {} anchors, {} inliers; all: {} anchors, {} inliers",
        one.anchors_matched, one.inliers, all.anchors_matched, all.inliers
    );
    assert!(one.localized() && all.localized(), "{} / {}", one.message, all.message);
    assert!(one.inliers >= SolveOptions::default().confident_inliers);
    assert_eq!(one.anchors_matched, 1);
    assert_eq!(all.anchors_matched, 3);
    // Not confident after the first anchor: the next ones are matched jointly.
    let strict =
        solve(&views, &anchors, &SolveOptions { confident_inliers: one.inliers + 1, ..Default::default() }).unwrap();
    assert!(strict.localized() && strict.anchors_matched >= 2 && strict.matches > one.matches, "{}", strict.message);
    for s in [&one, &all, &strict] {
        let (dt, dr) = cm(s.rig_from_map.unwrap().inverse().isometry(), &poses[1]);
        assert!(dt < 2.0 && dr < 1.0, "{dt} cm {dr} deg");
    }
}

#[test]
fn panorama_localizes_against_rgbd_anchors() {
    let cam = camera(384, 384, 90.0);
    let poses = orbit();
    let anchors = vec![anchor_at(0, &cam), anchor_at(2, &cam)];
    let pano_pose = poses[1];
    let pano = Equirectangular::new(1024, 512);
    let f = render_equirect(&bridge().scene, &pano, &pano_pose, &RenderOptions::default());
    let (views, _) = engine().panorama_views(ORB, "image", &image(&f), 4, None).unwrap();
    assert_eq!(views.len(), 4);
    let sol = solve(&views, &anchors, &SolveOptions::default()).unwrap();
    assert!(sol.localized(), "{}", sol.message);
    let est = *sol.rig_from_map.unwrap().inverse().isometry();
    let (dt, dr) = cm(&est, &pano_pose);
    println!(
        "panorama: {} inliers, err {dt:.2} cm {dr:.3} deg, fiducial {:.2} cm",
        sol.inliers,
        fiducial_error_cm(&est, &pano_pose)
    );
    assert!(dt < 5.0 && dr < 1.0, "{dt} cm {dr} deg");
}

#[test]
fn a_different_scene_is_not_localized() {
    let cam = camera(512, 384, 60.0);
    let a = anchor_at(0, &cam);
    let wall = sim_scene::library::spalling_wall(3, false).unwrap();
    let pose = sim_scene::look_at(
        &nalgebra::Point3::new(4.0, 0.0, 1.6),
        &nalgebra::Point3::new(0.0, 0.0, 1.5),
        &nalgebra::Vector3::z(),
    )
    .unwrap();
    let f = sim_scene::render_pinhole(&wall.scene, &cam, &pose, &RenderOptions::default());
    let sol = solve(&[ssl_view(&cam, &f)], &[a], &SolveOptions::default()).unwrap();
    println!("other scene: {:?} {}", sol.failure, sol.message);
    assert!(!sol.localized());
    assert!(sol.failure.is_some());
    assert!(sol.place(&Transform::identity(), None).is_none());
}
