//! The vision pipeline behind the RPCs, free of gRPC and the map store so it
//! can be tested on rendered scenes: anchors from RGB-D or posed images, query
//! views, the SSL / MSL alignment algebra and the recomputation of stored
//! alignments after a loop closure.

use std::collections::HashMap;
use std::sync::Arc;

use nalgebra::Isometry3;
use sim_kit::convert;
use sim_pose::Camera;
use sim_proto::v1 as pb;

use crate::Error;
use crate::anchor::{self, BuiltAnchor, PosedFeatures};
use crate::extract::{self, Extractors, bearing};
use crate::solve::{CandidateAnchor, QueryView};

/// The vision engine: extractors plus the pixel budget.
#[derive(Debug)]
pub struct Engine {
    pub extractors: Extractors,
    pub max_pixels: u64,
}

impl Engine {
    pub fn new(extractors: Extractors, max_pixels: u64) -> Self {
        Self { extractors, max_pixels }
    }

    /// RGB-D anchor: keypoints with valid depth, back-projected into `c_r`.
    pub fn rgbd_anchor(&self, ft: pb::FeatureType, v: &pb::RgbdView) -> Result<BuiltAnchor, Error> {
        let (img, k) = (req(v.image.as_ref(), "rgbd.image")?, req(v.camera.as_ref(), "rgbd.camera")?);
        let d = req(v.depth.as_ref(), "rgbd.depth")?;
        let ex = self.extractors.get(ft)?;
        let grey = extract::decode_grey("rgbd.image", img, self.max_pixels)?;
        extract::check_size("rgbd.image", &grey, k)?;
        let size = extract::mat_size(&grey);
        let depth = anchor::depth_metres("rgbd.depth", d, size, self.max_pixels)?;
        let f = ex.extract(&grey)?;
        let (keep, pts) = anchor::rgbd_points(&f, &extract::camera(k), &depth);
        anchor::finish(&f, &keep, pts, size, "the depth image")
    }

    /// Triangulated anchor from posed images (`pose` = `T_ci^mr`); the first image is the reference.
    pub fn posed_anchor(&self, ft: pb::FeatureType, images: &[pb::PosedImage]) -> Result<BuiltAnchor, Error> {
        if images.len() < 2 {
            return Err(Error::invalid("posed_images.images: triangulation needs at least 2 posed images"));
        }
        let ex = self.extractors.get(ft)?;
        let mut views = Vec::with_capacity(images.len());
        let mut size = (0, 0);
        for (i, p) in images.iter().enumerate() {
            let field = format!("posed_images.images[{i}]");
            let k = req(p.camera.as_ref(), &format!("{field}.camera"))?;
            let grey = extract::decode_grey(
                &format!("{field}.image"),
                req(p.image.as_ref(), &format!("{field}.image"))?,
                self.max_pixels,
            )?;
            extract::check_size(&format!("{field}.image"), &grey, k)?;
            if i == 0 {
                size = extract::mat_size(&grey);
            }
            let pose = convert::rigid(&format!("{field}.pose"), p.pose.as_ref())?;
            views.push(PosedFeatures {
                features: ex.extract(&grey)?,
                camera: extract::camera(k),
                map_from_camera: pose.iso,
            });
        }
        let (keep, pts) = anchor::triangulated_points(&views)?;
        anchor::finish(&views[0].features, &keep, pts, size, "triangulation of the posed images")
    }

    /// A pinhole query view with `rig_from_camera` (identity for SSL).
    pub fn pinhole_view(
        &self,
        ft: pb::FeatureType,
        field: &str,
        img: Option<&pb::EncodedImage>,
        k: Option<&pb::PinholeIntrinsics>,
        rig_from_camera: Isometry3<f64>,
    ) -> Result<QueryView, Error> {
        let k = req(k, &format!("{field}.camera"))?;
        let img = req(img, &format!("{field}.image"))?;
        let ex = self.extractors.get(ft)?;
        let f = extract::image_features(&format!("{field}.image"), img, k, &ex, self.max_pixels)?;
        let cam = extract::camera(k);
        let bearings = f.keypoints.iter().map(|kp| bearing(&cam, kp.x, kp.y)).collect();
        Ok(QueryView { features: f, bearings, camera: Camera::pinhole(rig_from_camera, k.fx, k.fy) })
    }
}

fn req<'a, T>(v: Option<&'a T>, field: &str) -> Result<&'a T, Error> {
    v.ok_or_else(|| Error::invalid(format!("{field}: missing")))
}

impl CandidateAnchor {
    /// A candidate from a freshly built anchor (tests, and right after CreateAnchor).
    pub fn from_built(name: &str, built: BuiltAnchor, map_from_ref: Isometry3<f64>) -> Arc<Self> {
        Arc::new(Self {
            name: name.into(),
            version: 1,
            map_from_ref,
            ref_frame: "c_r".into(),
            map_frame: "m_r".into(),
            features: built.features,
            global: built.global,
        })
    }
}

/// Eq. 4.3: `T_{m_q}^{m_r} = T_{c_q}^{m_r} (T_{c_q}^{m_q})^{-1}` — the device map
/// into the reference map, from the query pose in both maps.
pub fn alignment(map_from_query: &Isometry3<f64>, local_from_query: &Isometry3<f64>) -> Isometry3<f64> {
    map_from_query * local_from_query.inverse()
}

/// `T_{c_q}^{c_r} = (T_{c_r}^{m_r})^{-1} T_{c_q}^{m_r}`: the query in an anchor's camera.
pub fn query_in_anchor(map_from_ref: &Isometry3<f64>, map_from_query: &Isometry3<f64>) -> Isometry3<f64> {
    map_from_ref.inverse() * map_from_query
}

/// A stored alignment recomputed from its observations (no re-matching, §4.3).
#[derive(Debug, Clone)]
pub struct Recomputed {
    /// New `T_{m_q}^{m_r}`.
    pub map_from_local: Isometry3<f64>,
    /// New `T_{c_q}^{m_r}`.
    pub map_from_query: Isometry3<f64>,
    /// The anchor whose observation defined it.
    pub anchor: String,
}

/// Recomputes an alignment with the current anchor poses `T_{c_r}^{m_r}`
/// (`poses`, by anchor name): the observation with the most inliers among the
/// anchors with a known pose defines `T_{c_q}^{m_r} = T_{c_r}^{m_r} T_{c_q}^{c_r}`,
/// and the alignment follows from the stored `T_{c_q}^{m_q}` (Eq. 4.3). (The most
/// trusted single anchor is used instead of a mean: after a loop closure the
/// anchors of one alignment may move inconsistently, and a mean of
/// inconsistent rigid poses is no better than its best member.)
pub fn recompute(a: &pb::Alignment, poses: &HashMap<String, Isometry3<f64>>) -> Result<Option<Recomputed>, Error> {
    let Some(local) = a.query_local_pose.as_ref() else { return Ok(None) };
    let local = convert::rigid("alignment.query_local_pose", Some(local))?;
    let best = a.observations.iter().filter(|o| poses.contains_key(&o.anchor)).max_by_key(|o| o.inlier_count);
    let Some(o) = best else { return Ok(None) };
    let q_in_a = convert::rigid("alignment.observations.query_in_anchor", o.query_in_anchor.as_ref())?;
    let map_from_query = poses[&o.anchor] * q_in_a.iso;
    Ok(Some(Recomputed {
        map_from_local: alignment(&map_from_query, &local.iso),
        map_from_query,
        anchor: o.anchor.clone(),
    }))
}
