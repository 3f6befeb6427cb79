//! Test support: pixel-exact contours of rendered masks and crack scenes.
#![allow(dead_code)]

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use sim_geometry::camera::PinholeCamera;
use sim_scene::library::decal_frame;
use sim_scene::render::{RenderOptions, render_pinhole};
use sim_scene::{Quad, Scene, SceneBuilder, Texture};

/// The outer boundary of the largest 4-connected region of `mask` as a polygon
/// through pixel corners (its shoelace area equals the region's pixel count),
/// collinear corners removed. Pixel `(x, y)` covers `[x-½, x+½] x [y-½, y+½]`.
pub fn pixel_contour(mask: &[u8], w: usize, h: usize) -> Vec<Point2<f64>> {
    let on = |x: isize, y: isize| {
        x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h && mask[y as usize * w + x as usize] > 0
    };
    // Directed boundary edges between corner points (corner (i, j) = (i-½, j-½)),
    // object on the left when walking with y down (clockwise on screen).
    let mut next = std::collections::HashMap::new();
    for y in 0..h as isize {
        for x in 0..w as isize {
            if !on(x, y) {
                continue;
            }
            if !on(x, y - 1) {
                next.insert((x + 1, y), (x, y)); // top edge, right -> left
            }
            if !on(x, y + 1) {
                next.insert((x, y + 1), (x + 1, y + 1)); // bottom edge, left -> right
            }
            if !on(x - 1, y) {
                next.insert((x, y), (x, y + 1)); // left edge, down
            }
            if !on(x + 1, y) {
                next.insert((x + 1, y + 1), (x + 1, y)); // right edge, up
            }
        }
    }
    // Walk every loop; keep the longest (the outer boundary of the big region).
    let mut best: Vec<(isize, isize)> = Vec::new();
    let mut left = next.clone();
    while let Some(&start) = left.keys().min() {
        let mut ring = vec![start];
        let mut cur = start;
        while let Some(n) = left.remove(&cur) {
            if n == start {
                break;
            }
            ring.push(n);
            cur = n;
        }
        if ring.len() > best.len() {
            best = ring;
        }
    }
    let n = best.len();
    let mut out = Vec::new();
    for i in 0..n {
        let (a, b, c) = (best[(i + n - 1) % n], best[i], best[(i + 1) % n]);
        if (b.0 - a.0) * (c.1 - b.1) - (b.1 - a.1) * (c.0 - b.0) != 0 {
            out.push(Point2::new(b.0 as f64 - 0.5, b.1 as f64 - 0.5));
        }
    }
    out
}

/// A crack scene: a 4 m x 3 m wall in the plane x = 0 facing +x with a straight
/// crack decal of `length` x `width` metres centred at (0, 0, 1.5), rotated by
/// `angle_rad` in the wall plane.
pub struct CrackScene {
    pub scene: Scene,
    pub crack_id: u32,
    pub center: Point3<f64>,
}

pub fn crack_scene(length: f64, width: f64, angle_rad: f64) -> CrackScene {
    let mut b = SceneBuilder::new();
    let t_wall = b.add_texture(Texture::procedural(3));
    let t_crack = b.add_texture(sim_scene::procedural::spalling(5, 64));
    let wall = Quad {
        origin: Point3::new(0.0, -2.0, 0.0),
        edge_u: Vector3::new(0.0, 4.0, 0.0),
        edge_v: Vector3::new(0.0, 0.0, 3.0),
        tile_m: 1.0,
        subdivisions: 4,
    };
    let wall_id = b.add_quad("wall", t_wall, &wall).expect("wall");
    let center = Point3::new(0.0, 0.0, 1.5);
    let frame = decal_frame(center, &Vector3::x(), &Vector3::z()).expect("frame");
    let (c, s) = (angle_rad.cos(), angle_rad.sin());
    let (hl, hw) = (0.5 * length, 0.5 * width);
    let poly =
        [(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)].map(|(u, v)| Point2::new(c * u - s * v, s * u + c * v)).to_vec();
    let crack_id =
        b.add_decal("crack", t_crack, wall_id, frame, poly, Point2::new(-hl, -hl), [length, length]).expect("decal");
    CrackScene { scene: b.build(), crack_id, center }
}

/// Renders `surface` of `scene` as a 0/255 mask.
pub fn render_mask(scene: &Scene, camera: &PinholeCamera, pose: &Isometry3<f64>, surface: u32) -> Vec<u8> {
    let opts = RenderOptions { lighting: false, ..RenderOptions::default() };
    render_pinhole(scene, camera, pose, &opts).mask_of(surface)
}

/// Encodes an 8-bit grey PNG.
pub fn png_gray(data: &[u8], w: u32, h: u32) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().expect("png header");
        wr.write_image_data(data).expect("png data");
    }
    out
}
