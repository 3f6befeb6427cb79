//! Texture loading, sampling and the photo / procedural fallback.

use approx::assert_relative_eq;
use sim_scene::library::{BridgeConfig, bridge_abutment_with};
use sim_scene::texture::{data_dir, photo_paths};
use sim_scene::{Filter, Texture, TextureSource, Wrap};

/// Shi-Tomasi corner count (min eigenvalue of the 5x5 structure tensor, 9x9
/// non-maximum suppression) on the grey image: a proxy for ORB/SIFT keypoints.
fn corner_count(t: &Texture, threshold: f64) -> usize {
    let (w, h) = (t.width() as i64, t.height() as i64);
    let g = |x: i64, y: i64| {
        let p = t.texel(x, y);
        (f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])) / 3.0
    };
    let mut score = vec![0.0; (w * h) as usize];
    for y in 3..h - 3 {
        for x in 3..w - 3 {
            let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
            for dy in -2..=2 {
                for dx in -2..=2 {
                    let ix = g(x + dx + 1, y + dy) - g(x + dx - 1, y + dy);
                    let iy = g(x + dx, y + dy + 1) - g(x + dx, y + dy - 1);
                    a += ix * ix;
                    b += ix * iy;
                    c += iy * iy;
                }
            }
            score[(y * w + x) as usize] = 0.5 * (a + c - ((a - c).powi(2) + 4.0 * b * b).sqrt()) / 25.0;
        }
    }
    let mut n = 0;
    for y in 7..h - 7 {
        for x in 7..w - 7 {
            let s = score[(y * w + x) as usize];
            if s > threshold && (-4..=4).all(|dy| (-4..=4).all(|dx| score[((y + dy) * w + x + dx) as usize] <= s)) {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn procedural_texture_is_deterministic_and_feature_rich() {
    let a = Texture::procedural(11);
    assert_eq!(a, Texture::procedural(11));
    assert_ne!(a, Texture::procedural(12));
    assert_eq!((a.width(), a.height(), a.data().len()), (512, 512, 512 * 512 * 3));
    let corners = corner_count(&a, 100.0);
    assert!(corners > 400, "only {corners} corners");
    let spall = sim_scene::procedural::spalling(11, 256);
    let mean = |t: &Texture| t.data().iter().map(|&v| f64::from(v)).sum::<f64>() / t.data().len() as f64;
    assert!(mean(&spall) + 25.0 < mean(&a), "spalling is darker than concrete");
}

#[test]
fn bilinear_nearest_and_tiling() {
    let t = Texture::new(2, 1, vec![0, 0, 0, 200, 100, 50]).expect("texture");
    assert_eq!(t.sample(0.25, 0.5), [0.0; 3]);
    assert_eq!(t.sample(0.75, 0.5), [200.0, 100.0, 50.0]);
    assert_relative_eq!(t.sample(0.5, 0.5)[0], 100.0); // halfway between texel centres
    assert_eq!(t.sample(1.25, 7.5), t.sample(0.25, 0.5)); // repeat
    assert_eq!(t.sample(-0.75, 0.5), t.sample(0.25, 0.5));
    let m = t.clone().with_wrap(Wrap::Mirror);
    assert_eq!(m.sample(1.25, 0.5), m.sample(0.75, 0.5)); // mirrored second tile
    let n = t.with_filter(Filter::Nearest);
    assert_eq!(n.sample(0.49, 0.0), [0.0; 3]);
    assert_eq!(n.sample(0.51, 0.0), [200.0, 100.0, 50.0]);
    assert!(Texture::new(2, 2, vec![0; 5]).is_err());
    assert!(Texture::new(0, 2, vec![]).is_err());
}

#[test]
fn fallback_without_data_dir_is_procedural() {
    let (t, src) = Texture::photo_or_procedural_in(None, 3, 77);
    assert_eq!(src, TextureSource::Procedural { seed: 77 });
    assert_eq!(t, Texture::procedural(77));
    let missing = std::env::temp_dir().join("sim-scene-no-such-data-dir");
    let (_, src) = Texture::photo_or_procedural_in(Some(&missing), 0, 5);
    assert_eq!(src, TextureSource::Procedural { seed: 5 });
    let b = bridge_abutment_with(&BridgeConfig { use_photos: false, ..Default::default() }).expect("scene");
    assert!(b.texture_sources.iter().all(|s| matches!(s, TextureSource::Procedural { .. })));
    assert!(Texture::from_png(&missing).is_err());
}

#[test]
fn photos_load_when_the_data_dir_exists() {
    let Some(dir) = data_dir() else {
        eprintln!("no data directory (SIM_DATA_DIR or ../shared/data): photo path not tested");
        return;
    };
    let photos = photo_paths(&dir);
    assert!(!photos.is_empty(), "no photos under {}", dir.display());
    let (t, src) = Texture::photo_or_procedural(0, 1);
    assert_eq!(src, TextureSource::Photo(photos[0].clone()));
    assert!(t.width() > 100 && t.height() > 100);
    assert_eq!(t.wrap(), Wrap::Mirror);
    assert!(corner_count(&t, 100.0) > 50, "photo has features");
    let b = bridge_abutment_with(&BridgeConfig::default()).expect("scene");
    assert!(b.texture_sources.iter().all(|s| matches!(s, TextureSource::Photo(_))));
    // Grey masks and palette scribbles decode to RGB too.
    for sub in ["grabcut/masks", "grabcut/scribbles-1"] {
        if let Some(p) = std::fs::read_dir(dir.join(sub)).ok().and_then(|mut d| d.next()).and_then(|e| e.ok()) {
            let t = Texture::from_png(p.path()).expect("decode");
            assert_eq!(t.data().len(), t.width() as usize * t.height() as usize * 3);
        }
    }
}
