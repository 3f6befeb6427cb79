//! Cubemap decomposition of an equirectangular panorama (thesis §5.3.1).
//!
//! The panorama (rig) frame `m_q` follows the camera convention of
//! [`crate::camera`]: +z forward, x right, y down. The four side faces have
//! principal axes at 0°, 90°, 180° and 270° about the local y axis
//! (front +z, right +x, back -z, left -x); the optional up (-y) and down (+y)
//! faces complete the cube. Each face is an undistorted square pinhole camera
//! whose focal length follows from the field of view, `f = (s/2) / tan(fov/2)`
//! (the `K^{qi}` of §5.3.1); with `fov = 90°` the six faces tile the sphere.

use nalgebra::{Point2, Rotation3, Vector3};

use crate::camera::{Equirectangular, PinholeCamera};

/// Which faces to generate and their resolution / field of view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubemapSpec {
    /// 4 (side faces only, as in the thesis) or 6 (with up/down). Other values
    /// are treated as 4 if `< 6`, else 6.
    pub faces: u8,
    /// Face width = height in pixels.
    pub face_size: u32,
    /// Field of view of each face in degrees (90 for a true cube).
    pub fov_deg: f64,
}

impl Default for CubemapSpec {
    fn default() -> Self {
        Self { faces: 4, face_size: 1024, fov_deg: 90.0 }
    }
}

/// One cubemap face: a virtual pinhole camera at the sphere centre.
#[derive(Debug, Clone, PartialEq)]
pub struct CubeFace {
    /// `"front"`, `"right"`, `"back"`, `"left"`, `"up"` or `"down"`.
    pub name: &'static str,
    /// Undistorted square pinhole camera of the face.
    pub camera: PinholeCamera,
    /// Rotation `R_{m_q}^{c_qi}` mapping face-camera coordinates into the
    /// panorama/rig frame (`d_rig = rotation * d_face`); the MSL extrinsic
    /// `T_{c_qi}^{m_q}` of §5.3.1 is this rotation with zero translation.
    pub rotation: Rotation3<f64>,
}

impl CubeFace {
    /// Projects a rig-frame bearing into this face; `Some(pixel)` if it lands
    /// inside the face image ([`PinholeCamera::contains`]).
    pub fn project_bearing(&self, d_rig: &Vector3<f64>) -> Option<Point2<f64>> {
        let d = self.rotation.inverse_transform_vector(d_rig);
        self.camera.project(&d.into()).filter(|p| self.camera.contains(p))
    }
}

/// Builds the faces of a cubemap: 4 side faces (yaw 0°, 90°, 180°, 270° about +y)
/// and, if `spec.faces >= 6`, up (camera +z → rig -y, image down → rig +z) and
/// down (camera +z → rig +y, image down → rig -z).
pub fn cubemap_faces(spec: &CubemapSpec) -> Vec<CubeFace> {
    use std::f64::consts::FRAC_PI_2;
    let camera = PinholeCamera::from_hfov(spec.face_size, spec.face_size, spec.fov_deg);
    let y = Vector3::y_axis();
    let x = Vector3::x_axis();
    let mut faces = vec![
        ("front", Rotation3::identity()),
        ("right", Rotation3::from_axis_angle(&y, FRAC_PI_2)),
        ("back", Rotation3::from_axis_angle(&y, 2.0 * FRAC_PI_2)),
        ("left", Rotation3::from_axis_angle(&y, 3.0 * FRAC_PI_2)),
    ];
    if spec.faces >= 6 {
        faces.push(("up", Rotation3::from_axis_angle(&x, FRAC_PI_2)));
        faces.push(("down", Rotation3::from_axis_angle(&x, -FRAC_PI_2)));
    }
    faces.into_iter().map(|(name, rotation)| CubeFace { name, camera, rotation }).collect()
}

/// For every face pixel (row-major, `width * height` entries) the source pixel
/// `(u, v)` in the panorama, for bilinear sampling (OpenCV `remap` layout:
/// integer coordinates are pixel centres; `u` may need wrapping modulo `W`).
pub fn remap_table(face: &CubeFace, pano: &Equirectangular) -> Vec<(f32, f32)> {
    let cam = &face.camera;
    let mut out = Vec::with_capacity(cam.width as usize * cam.height as usize);
    for j in 0..cam.height {
        for i in 0..cam.width {
            let d = cam.unproject(&Point2::new(f64::from(i), f64::from(j)));
            let d_rig = face.rotation * d.into_inner();
            let p = pano.bearing_to_pixel(&d_rig).unwrap_or(Point2::new(0.0, 0.0));
            out.push((p.x as f32, p.y as f32));
        }
    }
    out
}

/// Index of the first face whose image contains the rig-frame bearing, if any.
pub fn face_for_bearing(faces: &[CubeFace], d_rig: &Vector3<f64>) -> Option<usize> {
    faces.iter().position(|f| f.project_bearing(d_rig).is_some())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn face_axes() {
        let faces = cubemap_faces(&CubemapSpec { faces: 6, face_size: 64, fov_deg: 90.0 });
        let z = Vector3::z();
        let expect = [z, Vector3::x(), -z, -Vector3::x(), -Vector3::y(), Vector3::y()];
        for (f, e) in faces.iter().zip(expect) {
            assert_relative_eq!(f.rotation * z, e, epsilon = 1e-12);
        }
        // Right face: image-right points backwards, image-down stays +y.
        assert_relative_eq!(faces[1].rotation * Vector3::x(), -z, epsilon = 1e-12);
        assert_relative_eq!(faces[1].rotation * Vector3::y(), Vector3::y(), epsilon = 1e-12);
    }

    #[test]
    fn remap_centre_of_front_face_is_pano_centre() {
        let faces = cubemap_faces(&CubemapSpec { faces: 4, face_size: 65, fov_deg: 90.0 });
        let pano = Equirectangular::new(400, 200);
        let t = remap_table(&faces[0], &pano);
        assert_eq!(t.len(), 65 * 65);
        let (u, v) = t[32 * 65 + 32];
        assert!((u - 199.5).abs() < 1e-3 && (v - 99.5).abs() < 1e-3, "{u} {v}");
    }
}
