//! Noise determinism and the posed-dataset writer.

use std::io::BufReader;

use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};
use sim_geometry::camera::PinholeCamera;
use sim_scene::library::{fronto_parallel_pose, spalling_wall};
use sim_scene::noise::{drift_poses, jitter_poses};
use sim_scene::{RenderOptions, SensorNoise, render_pinhole, write_posed_dataset};

fn setup() -> (sim_scene::library::WallScene, PinholeCamera, nalgebra::Isometry3<f64>) {
    let w = spalling_wall(5, false).expect("scene");
    let cam = PinholeCamera::new(300.0, 300.0, 159.5, 119.5, 320, 240);
    let pose = fronto_parallel_pose(&Point3::new(0.0, 0.0, 1.5), &Vector3::x(), 3.0).expect("pose");
    (w, cam, pose)
}

#[test]
fn noise_is_deterministic_given_a_seed() {
    let (w, cam, pose) = setup();
    let noisy = |seed| {
        let noise = SensorNoise { rgb_sigma: 4.0, depth_sigma_m: 0.015, seed };
        render_pinhole(&w.scene, &cam, &pose, &RenderOptions { noise: Some(noise), ..Default::default() })
    };
    let exact = render_pinhole(&w.scene, &cam, &pose, &RenderOptions::default());
    let (a, b, c) = (noisy(42), noisy(42), noisy(43));
    assert_eq!(a, b);
    assert_ne!(a.rgb, c.rgb);
    assert_ne!(a.depth_m, c.depth_m);
    assert_eq!(a.surface_id, exact.surface_id, "ids stay exact");
    // Depth noise has the requested sigma and zero mean; no-hit pixels stay 0.
    let diffs: Vec<f64> =
        a.depth_m.iter().zip(&exact.depth_m).filter(|(_, e)| **e > 0.0).map(|(n, e)| f64::from(n - e)).collect();
    let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
    let sd = (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / diffs.len() as f64).sqrt();
    assert!(mean.abs() < 1e-3 && (sd - 0.015).abs() < 1e-3, "mean {mean} sd {sd}");
    assert!(a.depth_m.iter().zip(&exact.depth_m).all(|(n, e)| (*e == 0.0) == (*n == 0.0)));
    let rgb_sd = (a.rgb.iter().zip(&exact.rgb).map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2)).sum::<f64>()
        / a.rgb.len() as f64)
        .sqrt();
    assert!((rgb_sd - 4.0).abs() < 0.3, "rgb sd {rgb_sd}");
}

#[test]
fn pose_drift_is_deterministic_and_grows() {
    let (_, _, pose) = setup();
    let poses = vec![pose; 50];
    let a = drift_poses(&poses, 0.01, 0.001, 9);
    assert_eq!(a, drift_poses(&poses, 0.01, 0.001, 9));
    assert_ne!(a, drift_poses(&poses, 0.01, 0.001, 10));
    let err = |p: &nalgebra::Isometry3<f64>| (p.translation.vector - pose.translation.vector).norm();
    assert!(err(&a[49]) > err(&a[0]), "drift accumulates");
    let j = jitter_poses(&poses, 0.01, 0.0, 1);
    assert!(j.iter().all(|p| err(p) < 0.1));
}

fn read_png16(path: &std::path::Path) -> (u32, u32, Vec<u16>) {
    let dec = png::Decoder::new(BufReader::new(std::fs::File::open(path).expect("open")));
    let mut r = dec.read_info().expect("info");
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).expect("frame");
    assert_eq!((info.color_type, info.bit_depth), (png::ColorType::Grayscale, png::BitDepth::Sixteen));
    (info.width, info.height, buf.chunks(2).map(|c| u16::from_be_bytes([c[0], c[1]])).collect())
}

#[test]
fn posed_dataset_layout_round_trips() {
    let (w, cam, pose) = setup();
    let dir = std::env::temp_dir().join(format!("sim-scene-ds-{}", std::process::id()));
    let poses = vec![pose, fronto_parallel_pose(&Point3::new(0.0, 1.0, 1.2), &Vector3::x(), 2.0).expect("pose")];
    let written = write_posed_dataset(&dir, &w.scene, &cam, &poses).expect("write");
    assert_eq!(written.len(), 2);
    let camera_txt = std::fs::read_to_string(dir.join("camera.txt")).expect("camera.txt");
    let value = |k: &str| {
        camera_txt
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{k} ")))
            .map(|v| v.trim().parse::<f64>().expect("number"))
    };
    assert_eq!((value("fx"), value("cy"), value("depth_scale")), (Some(300.0), Some(119.5), Some(1000.0)));
    let gt = std::fs::read_to_string(dir.join("groundtruth.txt")).expect("groundtruth");
    let rows: Vec<Vec<&str>> =
        gt.lines().filter(|l| !l.starts_with('#')).map(|l| l.split_whitespace().collect()).collect();
    assert_eq!(rows.len(), 2);
    for (row, p) in rows.iter().zip(&poses) {
        let v: Vec<f64> = row[1..].iter().map(|s| s.parse().expect("f64")).collect();
        assert!((Vector3::new(v[0], v[1], v[2]) - p.translation.vector).norm() < 1e-8);
        let q = UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5]));
        assert!(q.angle_to(&p.rotation) < 1e-8);
        assert!(dir.join("rgb").join(format!("{}.png", row[0])).is_file());
        // Depth PNG: fronto-parallel at 3 m -> 3000 units on the wall.
        let (dw, dh, depth) = read_png16(&dir.join("depth").join(format!("{}.png", row[0])));
        assert_eq!((dw, dh), (320, 240));
        let expect = (p.translation.vector.x * 1000.0).round() as u16;
        assert_eq!(depth[120 * 320 + 160], expect);
    }
    std::fs::remove_dir_all(&dir).ok();
}
