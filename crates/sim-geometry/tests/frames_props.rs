//! Frame algebra, quaternion/matrix round trips, Eq. 4.3 and Eq. 5.2.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use approx::assert_relative_eq;
use nalgebra::{Isometry3, Matrix4, Point3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use sim_geometry::frames::{
    Transform, alignment_from_msl_p3p, alignment_from_query_pose, alignment_from_ssl, msl_point_in_query_camera,
};
use sim_geometry::{CamQuery, CamRef, FrameError, MapQuery, MapRef, NamedTransform};

fn arb_tf<A: 'static, B: 'static>() -> impl Strategy<Value = Transform<A, B>> {
    (-3.2f64..3.2, -1.5f64..1.5, -3.2f64..3.2, prop::array::uniform3(-100.0f64..100.0))
        .prop_map(|(r, p, y, t)| Transform::from_parts(UnitQuaternion::from_euler_angles(r, p, y), Vector3::from(t)))
}

fn close<A, B>(a: &Transform<A, B>, b: &Transform<A, B>) -> bool {
    (a.to_matrix4() - b.to_matrix4()).abs().max() < 1e-9
}

proptest! {
    #[test]
    fn quat_round_trip(t in arb_tf::<MapRef, CamRef>()) {
        let (q, tr) = t.to_quat_translation();
        let back = Transform::<MapRef, CamRef>::from_quat_translation(q[0], q[1], q[2], q[3], tr).unwrap();
        prop_assert!(close(&t, &back));
        prop_assert!(q[0] >= 0.0);
    }

    #[test]
    fn matrix_round_trip(t in arb_tf::<MapRef, CamRef>()) {
        let back = Transform::<MapRef, CamRef>::from_matrix4(&t.to_matrix4()).unwrap();
        prop_assert!(close(&t, &back));
    }

    #[test]
    fn inverse_times_self_is_identity(t in arb_tf::<MapRef, CamRef>(), p in prop::array::uniform3(-10.0f64..10.0)) {
        prop_assert!(close(&(t.inverse() * t), &Transform::<CamRef, CamRef>::identity()));
        prop_assert!(close(&(t * t.inverse()), &Transform::<MapRef, MapRef>::identity()));
        let p = Point3::from(p);
        prop_assert!((t.inverse().transform_point(&t.transform_point(&p)) - p).norm() < 1e-9);
    }

    #[test]
    fn composition_is_associative_and_matches_points(
        a in arb_tf::<MapQuery, CamQuery>(), b in arb_tf::<CamQuery, CamRef>(), c in arb_tf::<CamRef, MapRef>(),
        p in prop::array::uniform3(-10.0f64..10.0))
    {
        let p = Point3::from(p);
        let abc = a * b * c;
        prop_assert!(close(&abc, &(a * (b * c))));
        let stepwise = a.transform_point(&b.transform_point(&c.transform_point(&p)));
        prop_assert!((abc.transform_point(&p) - stepwise).norm() < 1e-8);
    }

    #[test]
    fn ssl_eq_4_3_recovers_alignment(
        t_mq_mr in arb_tf::<MapQuery, MapRef>(), t_mr_cr in arb_tf::<MapRef, CamRef>(), t_cr_cq in arb_tf::<CamRef, CamQuery>())
    {
        // Ground truth chain: the query camera pose in m_q follows from the true alignment.
        let t_mq_cq = t_mq_mr * t_mr_cr * t_cr_cq;
        let est = alignment_from_ssl(t_mq_cq, t_cr_cq, t_mr_cr);
        prop_assert!(close(&est, &t_mq_mr));
    }

    #[test]
    fn eq_4_3_from_the_query_pose_places_the_device_map_in_the_reference_map(
        t_mq_mr in arb_tf::<MapQuery, MapRef>(), t_mr_cr in arb_tf::<MapRef, CamRef>(), t_cr_cq in arb_tf::<CamRef, CamQuery>(),
        p in prop::array::uniform3(-10.0f64..10.0))
    {
        let t_mq_cq = t_mq_mr * t_mr_cr * t_cr_cq;
        let t_mr_cq = t_mr_cr * t_cr_cq;
        let est = alignment_from_query_pose(&t_mr_cq, &t_mq_cq);
        // The opposite direction of alignment_from_ssl: device (m_q) points into m_r.
        prop_assert!(close(&est, &t_mq_mr.inverse()));
        prop_assert!(close(&est, &alignment_from_ssl(t_mq_cq, t_cr_cq, t_mr_cr).inverse()));
        // A point tracked by the device lands where the reference map has it.
        let x_mr = Point3::from(p);
        prop_assert!((est.transform_point(&t_mq_mr.transform_point(&x_mr)) - x_mr).norm() < 1e-8);
        // And the query camera itself: alignment * T_{c_q}^{m_q} = T_{c_q}^{m_r}.
        prop_assert!(close(&(est * t_mq_cq), &t_mr_cq));
    }
}

#[test]
fn validation_errors() {
    let bad = Transform::<MapRef, CamRef>::from_quat_translation(1.0, 0.1, 0.0, 0.0, Vector3::zeros());
    assert!(matches!(bad, Err(FrameError::NotUnitQuaternion { .. })));
    let nan = Transform::<MapRef, CamRef>::from_quat_translation(f64::NAN, 0.0, 0.0, 0.0, Vector3::zeros());
    assert_eq!(nan, Err(FrameError::NonFinite));
    let mut m = Matrix4::identity();
    m[(0, 0)] = 2.0;
    assert!(matches!(Transform::<MapRef, CamRef>::from_matrix4(&m), Err(FrameError::NotRigid { .. })));
    let mut refl = Matrix4::identity();
    refl[(2, 2)] = -1.0;
    assert!(Transform::<MapRef, CamRef>::from_matrix4(&refl).is_err());
    let mut proj = Matrix4::identity();
    proj[(3, 0)] = 0.5;
    assert!(Transform::<MapRef, CamRef>::from_matrix4(&proj).is_err());
}

#[test]
fn interpolation_endpoints_and_midpoint() {
    let a = Transform::<MapRef, CamRef>::from_parts(UnitQuaternion::identity(), Vector3::zeros());
    let b = Transform::<MapRef, CamRef>::from_parts(
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0),
        Vector3::new(2.0, 0.0, 0.0),
    );
    assert!(close(&a.interpolate(&b, 0.0), &a));
    assert!(close(&a.interpolate(&b, 1.0), &b));
    let m = a.interpolate(&b, 0.5);
    assert_relative_eq!(m.rotation().angle(), 0.5, epsilon = 1e-12);
    assert_relative_eq!(m.translation(), Vector3::new(1.0, 0.0, 0.0), epsilon = 1e-12);
}

#[test]
fn named_transforms_check_frames() {
    let a = Transform::<MapQuery, CamQuery>::from_parts(UnitQuaternion::identity(), Vector3::x()).to_named();
    let b = Transform::<CamQuery, CamRef>::from_parts(UnitQuaternion::identity(), Vector3::y()).to_named();
    assert_eq!(a.from_frame, "c_q");
    let ab = a.compose(&b).unwrap();
    assert_eq!((ab.to_frame.as_str(), ab.from_frame.as_str()), ("m_q", "c_r"));
    assert_relative_eq!(ab.iso.translation.vector, Vector3::new(1.0, 1.0, 0.0));
    let err = b.compose(&a).unwrap_err();
    assert_eq!((err.expected.as_str(), err.found.as_str()), ("c_r", "m_q"));
    assert!(Transform::<MapQuery, CamRef>::from_named(&ab).is_ok());
    assert!(Transform::<MapRef, CamRef>::from_named(&ab).is_err());
    let raw = NamedTransform { from_frame: "x".into(), to_frame: "y".into(), iso: Isometry3::identity() };
    assert_eq!(raw.inverse().to_frame, "x");
}

#[test]
fn msl_eq_5_2_and_p3p_composition() {
    let t_cqi_mq = Transform::<CamQuery, MapQuery>::from_parts(
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
        Vector3::zeros(),
    );
    let t_mq_mr = Transform::<MapQuery, MapRef>::from_parts(
        UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        Vector3::new(1.0, 2.0, 3.0),
    );
    let x = Point3::new(4.0, -1.0, 2.0);
    let pc = msl_point_in_query_camera(&t_cqi_mq, &t_mq_mr, &x);
    assert_relative_eq!(pc, t_cqi_mq.transform_point(&t_mq_mr.transform_point(&x)), epsilon = 1e-12);
    let t_cqi_mr = t_cqi_mq * t_mq_mr;
    let back = alignment_from_msl_p3p(&t_cqi_mq.inverse(), &t_cqi_mr);
    assert!(close(&back, &t_mq_mr));
}
