//! The rendered small-defect set of `sim-bench segmentation --rendered-defects`
//! (issue 16; labelled synthetic, exact truth): [`sim_scene::defects::small_defect_specs`],
//! 12 views of a painted spalling decal covering 0.2-5 % of a 640x480 frame at
//! 1-7.5 m, as (name, BGR image, truth mask).

use sim_segment::{Image, Mask};

/// Renders the standard set.
pub fn rendered_set() -> anyhow::Result<Vec<(String, Image, Mask)>> {
    let mut out = Vec::new();
    for spec in sim_scene::defects::small_defect_specs() {
        let v = sim_scene::defects::render_defect(&spec)?;
        let bgr: Vec<u8> = v.rgb.chunks_exact(3).flat_map(|c| [c[2], c[1], c[0]]).collect();
        let (w, h) = (v.camera.width, v.camera.height);
        println!("{}: defect {:.2} % of the frame", v.name, 100.0 * v.fraction());
        out.push((v.name, Image::from_bgr(w, h, bgr)?, Mask::from_bytes(w, h, v.mask)?));
    }
    Ok(out)
}
