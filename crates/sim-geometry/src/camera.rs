//! Camera models: OpenCV-style pinhole with radial-tangential distortion
//! (thesis Eq. 3.1–3.3) and equirectangular panoramas (§5.3.1).
//!
//! # Axis and pixel conventions
//!
//! Camera frame as in OpenCV: the camera looks along **+z**, **x right**,
//! **y down**. Pixel coordinates are continuous with **integer values at pixel
//! centres**; pixel `(0, 0)` covers `[-0.5, 0.5)²`, so an image of size
//! `w x h` spans `[-0.5, w - 0.5) x [-0.5, h - 0.5)`.

use nalgebra::{Matrix3, Matrix3x4, Point2, Point3, Unit, Vector3};

use crate::bvh::Ray;
use crate::frames::Transform;

/// OpenCV radial-tangential ("plumb bob") distortion coefficients
/// `(k1, k2, p1, p2, k3)` acting on normalised image coordinates.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Distortion {
    /// Radial coefficient of r².
    pub k1: f64,
    /// Radial coefficient of r⁴.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
    /// Radial coefficient of r⁶.
    pub k3: f64,
}

impl Distortion {
    /// No distortion.
    pub const NONE: Distortion = Distortion { k1: 0.0, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 };

    /// True if every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        *self == Self::NONE
    }

    /// Applies the OpenCV model to normalised coordinates `(x, y) = (X/Z, Y/Z)`:
    /// `x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)`,
    /// `y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y`.
    pub fn distort(&self, p: &Point2<f64>) -> Point2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Point2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Jacobian of [`Distortion::distort`] at `p` as `[[dxd/dx, dxd/dy], [dyd/dx, dyd/dy]]`.
    fn jacobian(&self, p: &Point2<f64>) -> [[f64; 2]; 2] {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * self.k3 * r2);
        [
            [
                radial + 2.0 * x * x * dr + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
                2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            ],
            [
                2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
                radial + 2.0 * y * y * dr + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
            ],
        ]
    }

    /// Inverts [`Distortion::distort`] by Newton's method (falling back to a
    /// damped step if the Jacobian is singular), iterating until the step is
    /// below 1e-14 or the residual below 1e-12·max(1,|p|) after at most 100 iterations.
    /// Inside the model's monotonic region the result satisfies
    /// `distort(undistort_normalized(p)) ≈ p` to ~1e-12.
    pub fn undistort_normalized(&self, pd: &Point2<f64>) -> Point2<f64> {
        if self.is_zero() || !(pd.x.is_finite() && pd.y.is_finite()) {
            return *pd;
        }
        let mut p = *pd;
        for _ in 0..100 {
            let f = self.distort(&p) - pd;
            if f.norm() < 1e-15 * (1.0 + pd.coords.norm()) {
                break;
            }
            let j = self.jacobian(&p);
            let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
            let step = if det.abs() > 1e-12 {
                nalgebra::Vector2::new((j[1][1] * f.x - j[0][1] * f.y) / det, (j[0][0] * f.y - j[1][0] * f.x) / det)
            } else {
                f * 0.5
            };
            p -= step;
            if !(p.x.is_finite() && p.y.is_finite()) {
                return *pd;
            }
            if step.norm() < 1e-14 {
                break;
            }
        }
        p
    }
}

/// A calibrated pinhole camera `K = [fx 0 cx; 0 fy cy; 0 0 1]` with OpenCV distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// Focal length in pixels along x.
    pub fx: f64,
    /// Focal length in pixels along y.
    pub fy: f64,
    /// Principal point x (pixels, integer = pixel centre).
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Lens distortion.
    pub distortion: Distortion,
}

impl PinholeCamera {
    /// Undistorted camera from intrinsics.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32) -> Self {
        Self { fx, fy, cx, cy, width, height, distortion: Distortion::NONE }
    }

    /// Undistorted camera with square pixels, centred principal point and the
    /// given horizontal field of view: `fx = fy = (w/2) / tan(hfov/2)`,
    /// `cx = (w-1)/2`, `cy = (h-1)/2` (thesis §5.3.1: cubemap `K^{qi}` from the fov).
    pub fn from_hfov(width: u32, height: u32, hfov_deg: f64) -> Self {
        let f = 0.5 * f64::from(width) / (0.5 * hfov_deg.to_radians()).tan();
        Self::new(f, f, 0.5 * (f64::from(width) - 1.0), 0.5 * (f64::from(height) - 1.0), width, height)
    }

    /// Intrinsic matrix `K` (thesis Eq. 3.1).
    pub fn k_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Projection matrix `P = K [R | t]` of thesis Eq. 3.1, where `[R | t]` is the
    /// world-to-camera transform `t_cam_world` (ignores distortion).
    pub fn projection_matrix<C, W>(&self, t_cam_world: &Transform<C, W>) -> Matrix3x4<f64> {
        let rt = t_cam_world.to_matrix4();
        self.k_matrix() * rt.fixed_view::<3, 4>(0, 0)
    }

    /// Projects a point in the camera frame to pixels (Eq. 3.2 plus distortion):
    /// `x = K · distort(X/Z, Y/Z)`. Returns `None` if `Z <= 0` (behind the camera)
    /// or the input is non-finite. The pixel may lie outside the image; see
    /// [`PinholeCamera::contains`].
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if p.z <= 0.0 || !p.iter().all(|c| c.is_finite()) {
            return None;
        }
        let n = Point2::new(p.x / p.z, p.y / p.z);
        let d = if self.distortion.is_zero() { n } else { self.distortion.distort(&n) };
        Some(Point2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy))
    }

    /// Normalised, undistorted image coordinates `(X/Z, Y/Z)` of a pixel.
    pub fn pixel_to_normalized(&self, px: &Point2<f64>) -> Point2<f64> {
        let d = Point2::new((px.x - self.cx) / self.fx, (px.y - self.cy) / self.fy);
        self.distortion.undistort_normalized(&d)
    }

    /// Unit bearing (camera frame) of the ray through a pixel — the back-projection
    /// `V = P⁺ x` of thesis Eq. 3.3 with distortion removed iteratively.
    pub fn unproject(&self, px: &Point2<f64>) -> Unit<Vector3<f64>> {
        let n = self.pixel_to_normalized(px);
        let v = Vector3::new(n.x, n.y, 1.0);
        Unit::try_new(v, 0.0).unwrap_or_else(Vector3::z_axis)
    }

    /// True if the pixel lies inside the image area `[-0.5, w-0.5) x [-0.5, h-0.5)`.
    pub fn contains(&self, px: &Point2<f64>) -> bool {
        px.x >= -0.5 && px.y >= -0.5 && px.x < f64::from(self.width) - 0.5 && px.y < f64::from(self.height) - 0.5
    }

    /// World-space ray `X(λ) = C + λ V` through a pixel (thesis Eq. 3.3) for a
    /// camera with pose `t_world_cam` (camera-to-world). `dir` is unit length,
    /// so `t` is in metres.
    pub fn ray_through_pixel<W, C>(&self, t_world_cam: &Transform<W, C>, px: &Point2<f64>) -> Ray {
        let d = self.unproject(px);
        Ray { origin: Point3::from(t_world_cam.translation()), dir: t_world_cam.transform_vector(&d) }
    }
}

/// An equirectangular panorama of `width x height` pixels (normally 2:1).
///
/// Longitude `lon = atan2(x, z)` is 0 at **+z** (image centre column) and grows
/// towards +x (right); latitude `lat = asin(y)` is positive **downwards** (+y), so
/// the top row looks at -y. With integer pixel centres:
/// `lon = 2π (u + 0.5)/W - π`, `lat = π (v + 0.5)/H - π/2`, and the bearing is
/// `(cos lat sin lon, sin lat, cos lat cos lon)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Equirectangular {
    /// Width in pixels (360° of longitude).
    pub width: u32,
    /// Height in pixels (180° of latitude).
    pub height: u32,
}

impl Equirectangular {
    /// Creates a panorama model.
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height }
    }

    /// Unit bearing (panorama frame) of a pixel.
    pub fn pixel_to_bearing(&self, px: &Point2<f64>) -> Unit<Vector3<f64>> {
        use std::f64::consts::PI;
        let lon = 2.0 * PI * (px.x + 0.5) / f64::from(self.width.max(1)) - PI;
        let lat = PI * (px.y + 0.5) / f64::from(self.height.max(1)) - 0.5 * PI;
        Unit::new_unchecked(Vector3::new(lat.cos() * lon.sin(), lat.sin(), lat.cos() * lon.cos()))
    }

    /// Pixel of a bearing (any non-zero length); `None` for a zero or non-finite
    /// vector. `u ∈ [-0.5, W-0.5)`, `v ∈ [-0.5, H-0.5]`.
    pub fn bearing_to_pixel(&self, d: &Vector3<f64>) -> Option<Point2<f64>> {
        use std::f64::consts::PI;
        let n = d.norm();
        if n <= 0.0 || !n.is_finite() {
            return None;
        }
        let lon = d.x.atan2(d.z);
        let lat = (d.y / n).clamp(-1.0, 1.0).asin();
        let mut u = (lon + PI) / (2.0 * PI) * f64::from(self.width) - 0.5;
        if u >= f64::from(self.width) - 0.5 {
            u -= f64::from(self.width);
        }
        let v = (lat + 0.5 * PI) / PI * f64::from(self.height) - 0.5;
        Some(Point2::new(u, v))
    }
}
