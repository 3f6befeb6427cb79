//! Exact ray-cast rendering: pinhole (with OpenCV distortion) and
//! equirectangular panoramas, producing RGB, depth and surface-id buffers.
//!
//! Pose convention: `world_from_camera` maps camera-frame points to the world
//! (`p_world = pose * p_cam`), the camera-to-world pose of `groundtruth.txt`.
//! Camera frame: OpenCV (x right, y down, z forward); panoramas use the same
//! frame with longitude 0 at +z (see [`sim_geometry::camera::Equirectangular`]).

use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{Isometry3, Point2, Point3, Unit, Vector3};
use sim_geometry::bvh::Ray;
use sim_geometry::camera::{Equirectangular, PinholeCamera};

use crate::noise::SensorNoise;
use crate::scene::{NO_SURFACE, Scene};

/// Rendering switches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderOptions {
    /// Apply the scene's fixed, view-independent Lambert shading (default true).
    pub lighting: bool,
    /// Rays stop at this distance (metres); farther surfaces read as "no hit".
    pub max_range_m: f64,
    /// Worker threads (`0` = available parallelism).
    pub threads: usize,
    /// Sensor noise added after rendering (`None` = exact).
    pub noise: Option<SensorNoise>,
    /// RGB written where no surface is hit.
    pub background: [u8; 3],
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self { lighting: true, max_range_m: 1000.0, threads: 0, noise: None, background: [170, 200, 235] }
    }
}

/// One rendered image with per-pixel ground truth, row-major, `width * height` pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// RGB8, `width * height * 3` bytes.
    pub rgb: Vec<u8>,
    /// Depth in metres, `0` = no hit. Pinhole frames hold z-depth (along the
    /// optical axis, like RGB-D sensors); panoramas hold range (distance to the centre).
    pub depth_m: Vec<f32>,
    /// Surface id per pixel, [`NO_SURFACE`] (`u32::MAX`) = none.
    pub surface_id: Vec<u32>,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl Frame {
    fn index(&self, x: u32, y: u32) -> Option<usize> {
        (x < self.width && y < self.height).then(|| y as usize * self.width as usize + x as usize)
    }

    /// RGB of pixel `(x, y)`, `None` outside the image (or if the buffers are short).
    pub fn rgb_at(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        let i = self.index(x, y)? * 3;
        let p = self.rgb.get(i..i + 3)?;
        Some([p[0], p[1], p[2]])
    }

    /// Depth of pixel `(x, y)` in metres (0 = no hit), `None` outside the image.
    pub fn depth_at(&self, x: u32, y: u32) -> Option<f32> {
        self.index(x, y).and_then(|i| self.depth_m.get(i).copied())
    }

    /// Surface id of pixel `(x, y)`, `None` outside the image.
    pub fn surface_at(&self, x: u32, y: u32) -> Option<u32> {
        self.index(x, y).and_then(|i| self.surface_id.get(i).copied())
    }

    /// Number of pixels showing surface `id`.
    pub fn count_surface(&self, id: u32) -> usize {
        self.surface_id.iter().filter(|&&s| s == id).count()
    }

    /// Binary mask (255 = surface `id`, 0 = other), `width * height` bytes.
    pub fn mask_of(&self, id: u32) -> Vec<u8> {
        self.surface_id.iter().map(|&s| if s == id { 255 } else { 0 }).collect()
    }
}

/// Rays per block handed to a worker.
const BLOCK_ROWS: u32 = 8;

/// Generic renderer: `bearing(px)` gives the camera-frame unit bearing of a pixel
/// centre and the factor turning ray length into stored depth.
fn render_with<F>(
    scene: &Scene,
    width: u32,
    height: u32,
    pose: &Isometry3<f64>,
    opts: &RenderOptions,
    bearing: F,
) -> Frame
where
    F: Fn(&Point2<f64>) -> Option<(Unit<Vector3<f64>>, f64)> + Sync,
{
    let n = width as usize * height as usize;
    let mut frame =
        Frame { rgb: vec![0; n * 3], depth_m: vec![0.0; n], surface_id: vec![NO_SURFACE; n], width, height };
    if n == 0 {
        return frame;
    }
    let origin = Point3::from(pose.translation.vector);
    let blocks = height.div_ceil(BLOCK_ROWS) as usize;
    let next = AtomicUsize::new(0);
    let threads = match opts.threads {
        0 => std::thread::available_parallelism().map_or(1, |t| t.get()),
        t => t,
    }
    .clamp(1, blocks);
    let work = || {
        let mut out = Vec::new();
        loop {
            let b = next.fetch_add(1, Ordering::Relaxed);
            if b >= blocks {
                break out;
            }
            let y0 = b as u32 * BLOCK_ROWS;
            let y1 = (y0 + BLOCK_ROWS).min(height);
            let mut px_out = Vec::with_capacity(((y1 - y0) * width) as usize);
            for y in y0..y1 {
                for x in 0..width {
                    let px = Point2::new(f64::from(x), f64::from(y));
                    let shaded = bearing(&px).and_then(|(d, k)| {
                        let ray = Ray::new(origin, pose.rotation * d.into_inner());
                        scene.trace(&ray, opts.max_range_m, opts.lighting).map(|h| (h, k))
                    });
                    px_out.push(shaded.map(|(h, k)| (h.rgb, (h.hit.t * k) as f32, h.surface_id)));
                }
            }
            out.push((y0, px_out));
        }
    };
    let results: Vec<_> = if threads == 1 {
        vec![work()]
    } else {
        std::thread::scope(|s| {
            let handles: Vec<_> = (0..threads).map(|_| s.spawn(work)).collect();
            handles.into_iter().filter_map(|h| h.join().ok()).collect()
        })
    };
    let bg = opts.background;
    for (y0, pixels) in results.into_iter().flatten() {
        let base = y0 as usize * width as usize;
        for (i, p) in pixels.into_iter().enumerate() {
            let j = base + i;
            match p {
                Some((rgb, depth, id)) => {
                    for (dst, c) in frame.rgb[j * 3..j * 3 + 3].iter_mut().zip(rgb) {
                        *dst = c.round().clamp(0.0, 255.0) as u8;
                    }
                    frame.depth_m[j] = depth;
                    frame.surface_id[j] = id;
                }
                None => frame.rgb[j * 3..j * 3 + 3].copy_from_slice(&bg),
            }
        }
    }
    if let Some(noise) = &opts.noise {
        noise.apply(&mut frame);
    }
    frame
}

/// Renders a pinhole image (distortion applied through [`PinholeCamera::unproject`])
/// from `world_from_camera`. Depth is z-depth in metres.
pub fn render_pinhole(
    scene: &Scene,
    camera: &PinholeCamera,
    world_from_camera: &Isometry3<f64>,
    opts: &RenderOptions,
) -> Frame {
    render_with(scene, camera.width, camera.height, world_from_camera, opts, |px| {
        let d = camera.unproject(px);
        (d.z > 0.0 && d.iter().all(|c| c.is_finite())).then_some((d, d.z))
    })
}

/// Renders an equirectangular panorama centred at `world_from_camera`
/// (panorama frame = OpenCV camera frame). Depth is range in metres.
pub fn render_equirect(
    scene: &Scene,
    pano: &Equirectangular,
    world_from_camera: &Isometry3<f64>,
    opts: &RenderOptions,
) -> Frame {
    render_with(scene, pano.width, pano.height, world_from_camera, opts, |px| Some((pano.pixel_to_bearing(px), 1.0)))
}

/// World-space ray through pixel `px` of a pinhole camera at `world_from_camera`
/// (unit direction, so `t` is in metres) — the ray the renderer casts.
pub fn pixel_ray(camera: &PinholeCamera, world_from_camera: &Isometry3<f64>, px: &Point2<f64>) -> Ray {
    Ray::new(
        Point3::from(world_from_camera.translation.vector),
        world_from_camera.rotation * camera.unproject(px).into_inner(),
    )
}

/// Projects a world point into a pinhole camera at `world_from_camera`
/// (`None` behind the camera); the pixel may lie outside the image.
pub fn project_world(
    camera: &PinholeCamera,
    world_from_camera: &Isometry3<f64>,
    p: &Point3<f64>,
) -> Option<Point2<f64>> {
    camera.project(&world_from_camera.inverse_transform_point(p))
}

/// OpenCV-convention pose at `eye` looking at `target`: z towards the target,
/// y as close to `-up` (image down) as possible. `None` if `eye == target` or
/// the view direction is parallel to `up`.
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>, up: &Vector3<f64>) -> Option<Isometry3<f64>> {
    let z = (target - eye).try_normalize(1e-12)?;
    (-up).cross(&z).try_normalize(1e-12)?;
    Some(Isometry3::face_towards(eye, target, &(-up)))
}
