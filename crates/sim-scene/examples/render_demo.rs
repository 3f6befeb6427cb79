//! Renders the bridge scene (pinhole + panorama), prints timings and writes PNGs.
//!
//! `cargo run --release -p sim-scene --example render_demo -- [out_dir] [subdivisions]`

use std::time::Instant;

use nalgebra::Point3;
use sim_geometry::camera::{Equirectangular, PinholeCamera};
use sim_scene::dataset::{write_depth_png, write_rgb_png, write_surface_png};
use sim_scene::library::{BridgeConfig, bridge_abutment_with};
use sim_scene::{RenderOptions, look_at, render_equirect, render_pinhole};

fn views_pose(_b: &sim_scene::library::BridgeScene) -> Result<nalgebra::Isometry3<f64>, &'static str> {
    look_at(&Point3::new(14.0, -9.0, 2.5), &Point3::new(6.0, 0.0, 2.0), &nalgebra::Vector3::z()).ok_or("bad view")
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = std::path::PathBuf::from(args.next().unwrap_or_else(|| "/tmp/sim-scene-demo".into()));
    let subdiv: u32 = args.next().and_then(|s| s.parse().ok()).unwrap_or(14);
    std::fs::create_dir_all(&out)?;
    let t0 = Instant::now();
    let bridge = bridge_abutment_with(&BridgeConfig { subdivisions: subdiv, ..Default::default() })?;
    println!(
        "build: {} triangles in {:.3} s, textures {:?}",
        bridge.scene.mesh().len(),
        t0.elapsed().as_secs_f64(),
        bridge.texture_sources
    );
    let cam = PinholeCamera::new(500.0, 500.0, 319.5, 239.5, 640, 480);
    let views = [
        ("overview", look_at(&Point3::new(14.0, -9.0, 2.5), &Point3::new(6.0, 0.0, 2.0), &nalgebra::Vector3::z())),
        ("spalling", look_at(&Point3::new(3.0, -2.0, 1.5), &Point3::new(0.0, -2.0, 1.4), &nalgebra::Vector3::z())),
    ];
    for (name, pose) in views {
        let pose = pose.ok_or("bad view")?;
        for threads in [1, 0] {
            let opts = RenderOptions { threads, ..Default::default() };
            let t = Instant::now();
            let f = render_pinhole(&bridge.scene, &cam, &pose, &opts);
            println!("{name} 640x480 threads={threads}: {:.3} s", t.elapsed().as_secs_f64());
            if threads == 0 {
                write_rgb_png(out.join(format!("{name}.png")), &f)?;
                write_depth_png(out.join(format!("{name}_depth.png")), &f, 1000.0)?;
                write_surface_png(out.join(format!("{name}_ids.png")), &f)?;
            }
        }
    }
    // Raw BVH cost of the same rays, for comparison with full shading.
    let pose = views_pose(&bridge)?;
    let rays: Vec<_> = (0..480u32)
        .flat_map(|y| (0..640u32).map(move |x| (x, y)))
        .map(|(x, y)| sim_scene::render::pixel_ray(&cam, &pose, &nalgebra::Point2::new(f64::from(x), f64::from(y))))
        .collect();
    let t = Instant::now();
    let hits = bridge.scene.bvh().intersect_batch(&rays, 1000.0);
    println!(
        "raw intersect_batch 640x480 (1 thread): {:.3} s, {} hits",
        t.elapsed().as_secs_f64(),
        hits.iter().flatten().count()
    );
    let pano = Equirectangular::new(2048, 1024);
    let pose = look_at(&Point3::new(5.0, -3.0, 1.6), &Point3::new(10.0, 0.0, 1.6), &nalgebra::Vector3::z())
        .ok_or("bad view")?;
    let t = Instant::now();
    let f = render_equirect(&bridge.scene, &pano, &pose, &RenderOptions::default());
    println!("panorama 2048x1024: {:.3} s", t.elapsed().as_secs_f64());
    write_rgb_png(out.join("pano.png"), &f)?;
    Ok(())
}
