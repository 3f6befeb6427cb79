//! Demo step: segment a rendered spalling region of known area with simulated
//! clicks, measure it by ray casting onto the scene mesh (sent in the request,
//! as a headset's spatial mesh would be), store it as an annotation, and
//! compare measured with true area. The scene is synthetic (sim-scene), so the
//! true area is exact.

use nalgebra::{Point2, Point3, Vector3};
use serde_json::{Value, json};
use sim_geometry::camera::{Distortion, PinholeCamera};
use sim_proto::v1 as pb;
use sim_proto::v1::segmentation_service_client::SegmentationServiceClient;
use tonic::transport::Channel;

use crate::{authed, png_gray, png_rgb};

pub async fn run(channel: Channel, tok: &str, inspection: &str) -> anyhow::Result<Value> {
    let wall = sim_scene::library::spalling_wall(11, false)?;
    let sp = &wall.spalling;
    let centre = sp.boundary_world.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / sp.boundary_world.len() as f64;
    let centre = Point3::from(centre);
    let distance = 2.5;
    let eye = centre + sp.normal.into_inner() * distance;
    let pose = sim_scene::render::look_at(&eye, &centre, &Vector3::z())
        .ok_or_else(|| anyhow::anyhow!("degenerate camera pose"))?;
    let camera = PinholeCamera {
        fx: 900.0,
        fy: 900.0,
        cx: 640.0,
        cy: 480.0,
        width: 1280,
        height: 960,
        distortion: Distortion::default(),
    };
    let frame =
        sim_scene::render::render_pinhole(&wall.scene, &camera, &pose, &sim_scene::render::RenderOptions::default());

    // Simulated clicks: the projected region centre (positive) and two wall
    // points well outside it (negative).
    let px = |p: &Point3<f64>| sim_scene::render::project_world(&camera, &pose, p);
    let c = px(&centre).ok_or_else(|| anyhow::anyhow!("region centre not visible"))?;
    let seed = |p: Point2<f64>, label: pb::SeedLabel| pb::Seed {
        label: label as i32,
        position: Some(pb::seed::Position::Pixel(pb::Point2 { x: p.x + 0.5, y: p.y + 0.5 })),
    };
    let seeds = vec![
        seed(c, pb::SeedLabel::Positive),
        seed(Point2::new(80.0, 80.0), pb::SeedLabel::Negative),
        seed(Point2::new(1200.0, 880.0), pb::SeedLabel::Negative),
    ];
    let image = pb::EncodedImage {
        encoding: pb::ImageEncoding::Png as i32,
        data: png_rgb(&frame.rgb, frame.width, frame.height)?,
    };
    let mut seg = SegmentationServiceClient::new(channel);
    let segmented =
        seg.segment(authed(tok, pb::SegmentRequest { image: Some(image), seeds, ..Default::default() })?).await;
    // Boundary: the segmented region when Segment is available, else the
    // rendered ground-truth mask's outline (said so in the report).
    let (boundary, source, iou) = match segmented {
        Ok(r) => {
            let r = r.into_inner();
            let region = r
                .regions
                .iter()
                .max_by_key(|g| g.pixel_area)
                .cloned()
                .ok_or_else(|| anyhow::anyhow!("segmentation found no region"))?;
            let truth = frame.mask_of(sp.surface_id);
            let iou = mask_iou(&r.mask.map(|m| m.data).unwrap_or_default(), &truth, frame.width, frame.height);
            (region.exterior.unwrap_or_default(), "segment", iou)
        }
        Err(e) if e.code() == tonic::Code::Unimplemented => {
            let pts =
                sp.boundary_world.iter().filter_map(px).map(|p| pb::Point2 { x: p.x + 0.5, y: p.y + 0.5 }).collect();
            (pb::Polygon2 { points: pts }, "projected ground truth (Segment not available)", None)
        }
        Err(e) => return Err(e.into()),
    };
    let mesh = wall.scene.mesh();
    let mesh = pb::Mesh {
        frame: "m_r".into(),
        vertices: mesh.vertices.iter().flat_map(|v| [v.x, v.y, v.z]).collect(),
        indices: mesh.triangles.iter().flatten().copied().collect(),
    };
    let q = pose.rotation.quaternion();
    let t = pose.translation.vector;
    let camera_pose = pb::RigidTransform {
        from_frame: "c".into(),
        to_frame: "m_r".into(),
        rotation: Some(pb::Quaternion { w: q.w, x: q.i, y: q.j, z: q.k }),
        translation: Some(pb::Vector3 { x: t.x, y: t.y, z: t.z }),
    };
    let k = pb::PinholeIntrinsics {
        fx: camera.fx,
        fy: camera.fy,
        cx: camera.cx,
        cy: camera.cy,
        width: camera.width,
        height: camera.height,
        distortion: None,
    };
    let resp = seg
        .measure(authed(
            tok,
            pb::MeasureRequest {
                boundary: Some(boundary),
                camera: Some(k),
                camera_pose: Some(camera_pose),
                surface: Some(pb::measure_request::Surface::Mesh(mesh)),
                kind: pb::MeasureKind::Area as i32,
                annotation_parent: inspection.to_string(),
                annotation: Some(pb::Annotation {
                    defect_type: pb::DefectType::Spalling as i32,
                    notes: "measured by the demo".into(),
                    ..Default::default()
                }),
                request_id: format!("{inspection}-measure"),
                ..Default::default()
            },
        )?)
        .await?
        .into_inner();
    let err_pct = 100.0 * (resp.area_m2 - sp.area_m2) / sp.area_m2;
    println!(
        "  spalling (synthetic scene, {distance} m): boundary from {source}{}; measured {:.4} m² vs true {:.4} m² ({err_pct:+.2} %), GSD {:.2} mm/px, {} of {} rays hit; stored as {}",
        iou.map(|i| format!(" (IoU {i:.3} vs truth)")).unwrap_or_default(),
        resp.area_m2,
        sp.area_m2,
        resp.gsd_mm_per_px,
        resp.rays_total - resp.rays_missed,
        resp.rays_total,
        resp.annotation.as_ref().map(|a| a.name.as_str()).unwrap_or("-"),
    );
    let _ = png_gray; // used by other steps
    Ok(json!({
        "step": "measure", "synthetic": true, "boundary_source": source, "segment_iou": iou,
        "true_area_m2": sp.area_m2, "measured_area_m2": resp.area_m2, "area_error_pct": err_pct,
        "working_distance_m": resp.working_distance_m, "gsd_mm_per_px": resp.gsd_mm_per_px,
        "rays_total": resp.rays_total, "rays_missed": resp.rays_missed,
        "annotation": resp.annotation.map(|a| a.name),
    }))
}

fn mask_iou(png: &[u8], truth: &[u8], w: u32, h: u32) -> Option<f64> {
    let mask = crate::decode_gray(png)?;
    if mask.len() != (w * h) as usize {
        return None;
    }
    let (mut i, mut u) = (0u64, 0u64);
    for (a, b) in mask.iter().zip(truth) {
        let (a, b) = (*a > 127, *b > 127);
        i += u64::from(a && b);
        u += u64::from(a || b);
    }
    (u > 0).then(|| i as f64 / u as f64)
}
