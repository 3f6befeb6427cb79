//! Real-data check on the GrabCut benchmark (skips when the data is missing, unless CI=true).

use sim_segment::eval::{EvalConfig, run_with};

#[test]
fn grabcut_default_backend_on_real_images() {
    let Some(dir) = sim_data::find("grabcut", "images").expect("data") else {
        println!("skipped: no data at {}", sim_data::root().join("grabcut").display());
        return;
    };
    let seg = sim_segment::default_segmenter();
    let cfg = EvalConfig { limit: Some(6), ..EvalConfig::default() };
    let r = run_with(&dir, &seg, &cfg).expect("eval");
    println!("grabcut[6] NoC@90={:.2} mIoU@5={:.3}", r.noc90, r.miou5);
    assert_eq!(r.images, 6);
    assert!(r.miou5 > 0.85, "mIoU@5 {}", r.miou5);
    assert!(r.noc90 < 8.0, "NoC@90 {}", r.noc90);
    let json = serde_json::to_string(&r).expect("serialise");
    assert!(json.contains("\"noc90\""));
}
