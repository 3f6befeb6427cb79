//! Query views: a pinhole image (SSL, or one camera of a rig with its pose in
//! the device map, §5.2), or the cubemap faces of an equirectangular panorama
//! (thesis §5.3.1): each face an undistorted pinhole camera at the sphere
//! centre, resampled bilinearly with `sim_geometry::cubemap::remap_table`, all
//! faces one central rig (`rig_from_camera` = the face rotation `T_{c_qi}^{m_q}`).

use nalgebra::{Translation3, UnitQuaternion};
use opencv::core::Mat;
use opencv::prelude::*;
use sim_geometry::camera::{Equirectangular, PinholeCamera};
use sim_geometry::cubemap::{CubeFace, CubemapSpec, cubemap_faces, remap_table};
use sim_geometry::{CamQuery, Transform};
use sim_pose::Camera;

use crate::extract::{FeatureType, bearing};
use crate::image::{self, EncodedImage};
use crate::solve::QueryView;
use crate::{Engine, Error, Rig};

impl Engine {
    /// A pinhole query view with its camera's pose in the rig (identity for
    /// SSL, `T_{c_qi}^{m_q}` for a rig camera). `field` names the view in
    /// errors (`{field}.image`).
    pub fn pinhole_view(
        &self,
        ft: FeatureType,
        field: &str,
        image: &EncodedImage,
        camera: &PinholeCamera,
        rig_from_camera: Transform<Rig, CamQuery>,
    ) -> Result<QueryView, Error> {
        let ex = self.extractors.get(ft)?;
        let image_field = format!("{field}.image");
        let grey = image::decode_grey(&image_field, image, self.max_pixels)?;
        image::check_size(&image_field, &grey, camera)?;
        let f = ex.extract(&grey)?;
        let bearings = f.keypoints.iter().map(|kp| bearing(camera, kp.x, kp.y)).collect();
        let (w, h) = image::mat_size(&grey);
        Ok(QueryView {
            features: f,
            image_size: (w, h),
            bearings,
            camera: Camera::pinhole(*rig_from_camera.isometry(), camera.fx, camera.fy),
        })
    }

    /// An equirectangular panorama's cubemap faces as query views (`faces`:
    /// 6, else the 4 side faces; `face_size` in pixels, default a quarter of
    /// the panorama's width), plus the panorama's size. `field` names the
    /// image in errors.
    pub fn panorama_views(
        &self,
        ft: FeatureType,
        field: &str,
        image: &EncodedImage,
        faces: u32,
        face_size: Option<u32>,
    ) -> Result<(Vec<QueryView>, Equirectangular), Error> {
        let grey = image::decode_grey(field, image, self.max_pixels)?;
        let (w, h) = image::mat_size(&grey);
        if w != 2 * h || h < 8 {
            return Err(Error::invalid(field, format!("an equirectangular panorama must be 2:1, got {w}x{h}")));
        }
        let pano = Equirectangular::new(w, h);
        let px = grey.data_bytes().map_err(|e| Error::Internal(format!("panorama pixels: {e}")))?.to_vec();
        let face_size = face_size.unwrap_or((w / 4).max(16));
        let spec = CubemapSpec { faces: if faces == 6 { 6 } else { 4 }, face_size, fov_deg: 90.0 };
        let ex = self.extractors.get(ft)?;
        let mut out = Vec::new();
        for face in cubemap_faces(&spec) {
            let m = render_face(&face, &px, &pano)?;
            let f = ex.extract(&m)?;
            let bearings = f.keypoints.iter().map(|k| bearing(&face.camera, k.x, k.y)).collect();
            let rig_from_camera = nalgebra::Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_rotation_matrix(&face.rotation),
            );
            out.push(QueryView {
                features: f,
                image_size: (face_size, face_size),
                bearings,
                camera: Camera::pinhole(rig_from_camera, face.camera.fx, face.camera.fy),
            });
        }
        Ok((out, pano))
    }
}

/// Bilinear sample of a grey equirectangular image at `(u, v)` (pixel centres
/// at integers), wrapping in longitude and clamping in latitude.
fn sample(px: &[u8], w: usize, h: usize, u: f32, v: f32) -> u8 {
    let (u0, v0) = (u.floor(), v.floor());
    let (fu, fv) = (u - u0, v - v0);
    let wrap = |x: i64| x.rem_euclid(w as i64) as usize;
    let clamp = |y: i64| y.clamp(0, h as i64 - 1) as usize;
    let (x0, x1) = (wrap(u0 as i64), wrap(u0 as i64 + 1));
    let (y0, y1) = (clamp(v0 as i64), clamp(v0 as i64 + 1));
    let at = |x: usize, y: usize| f32::from(px[y * w + x]);
    let top = at(x0, y0) * (1.0 - fu) + at(x1, y0) * fu;
    let bot = at(x0, y1) * (1.0 - fu) + at(x1, y1) * fu;
    (top * (1.0 - fv) + bot * fv).round().clamp(0.0, 255.0) as u8
}

/// Renders one cubemap face (8-bit grey) from a grey panorama's pixels.
pub fn render_face(face: &CubeFace, pano_px: &[u8], pano: &Equirectangular) -> Result<Mat, Error> {
    let (w, h) = (pano.width as usize, pano.height as usize);
    let table = remap_table(face, pano);
    let px: Vec<u8> = table.iter().map(|&(u, v)| sample(pano_px, w, h, u, v)).collect();
    let n = face.camera.width as i32;
    let m = Mat::new_rows_cols_with_data(n, n, &px).map_err(|e| Error::Internal(format!("face image: {e}")))?;
    m.try_clone().map_err(|e| Error::Internal(format!("face image: {e}")))
}
