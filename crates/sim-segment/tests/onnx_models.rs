//! Build tiny ONNX models by hand (a prost subset of onnx.proto) and run them through the
//! real ort path: a click-map model (logits = pos - neg + 0*image + 0*prev) and a SAM-style
//! encoder (mean over channels) + decoder (logits = emb - mean(point coords)).

use prost::Message;
use sim_segment::onnx::{ClickMapSegmenter, PromptSegmenter};
use sim_segment::{Image, Seed, SegmentInput, Segmenter};
use std::path::{Path, PathBuf};

#[derive(Clone, PartialEq, Message)]
struct ModelProto {
    #[prost(int64, tag = "1")]
    ir_version: i64,
    #[prost(string, tag = "2")]
    producer_name: String,
    #[prost(message, optional, tag = "7")]
    graph: Option<GraphProto>,
    #[prost(message, repeated, tag = "8")]
    opset_import: Vec<OperatorSetIdProto>,
}
#[derive(Clone, PartialEq, Message)]
struct OperatorSetIdProto {
    #[prost(string, tag = "1")]
    domain: String,
    #[prost(int64, tag = "2")]
    version: i64,
}
#[derive(Clone, PartialEq, Message)]
struct GraphProto {
    #[prost(message, repeated, tag = "1")]
    node: Vec<NodeProto>,
    #[prost(string, tag = "2")]
    name: String,
    #[prost(message, repeated, tag = "5")]
    initializer: Vec<TensorProto>,
    #[prost(message, repeated, tag = "11")]
    input: Vec<ValueInfoProto>,
    #[prost(message, repeated, tag = "12")]
    output: Vec<ValueInfoProto>,
}
#[derive(Clone, PartialEq, Message)]
struct NodeProto {
    #[prost(string, repeated, tag = "1")]
    input: Vec<String>,
    #[prost(string, repeated, tag = "2")]
    output: Vec<String>,
    #[prost(string, tag = "3")]
    name: String,
    #[prost(string, tag = "4")]
    op_type: String,
    #[prost(message, repeated, tag = "5")]
    attribute: Vec<AttributeProto>,
}
#[derive(Clone, PartialEq, Message)]
struct AttributeProto {
    #[prost(string, tag = "1")]
    name: String,
    #[prost(int64, tag = "3")]
    i: i64,
    #[prost(int64, repeated, tag = "8")]
    ints: Vec<i64>,
    #[prost(int32, tag = "20")]
    r#type: i32,
}
#[derive(Clone, PartialEq, Message)]
struct TensorProto {
    #[prost(int64, repeated, tag = "1")]
    dims: Vec<i64>,
    #[prost(int32, tag = "2")]
    data_type: i32,
    #[prost(float, repeated, tag = "4")]
    float_data: Vec<f32>,
    #[prost(string, tag = "8")]
    name: String,
}
#[derive(Clone, PartialEq, Message)]
struct ValueInfoProto {
    #[prost(string, tag = "1")]
    name: String,
    #[prost(message, optional, tag = "2")]
    r#type: Option<TypeProto>,
}
#[derive(Clone, PartialEq, Message)]
struct TypeProto {
    #[prost(message, optional, tag = "1")]
    tensor_type: Option<TensorTypeProto>,
}
#[derive(Clone, PartialEq, Message)]
struct TensorTypeProto {
    #[prost(int32, tag = "1")]
    elem_type: i32,
    #[prost(message, optional, tag = "2")]
    shape: Option<TensorShapeProto>,
}
#[derive(Clone, PartialEq, Message)]
struct TensorShapeProto {
    #[prost(message, repeated, tag = "1")]
    dim: Vec<Dimension>,
}
#[derive(Clone, PartialEq, Message)]
struct Dimension {
    #[prost(int64, optional, tag = "1")]
    dim_value: Option<i64>,
    #[prost(string, optional, tag = "2")]
    dim_param: Option<String>,
}

const FLOAT: i32 = 1;

/// Dimension spec: a number, or a symbolic name.
enum D {
    N(i64),
    P(&'static str),
}

fn vi(name: &str, dims: &[D]) -> ValueInfoProto {
    let dim = dims
        .iter()
        .map(|d| match d {
            D::N(v) => Dimension { dim_value: Some(*v), dim_param: None },
            D::P(p) => Dimension { dim_value: None, dim_param: Some(p.to_string()) },
        })
        .collect();
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            tensor_type: Some(TensorTypeProto { elem_type: FLOAT, shape: Some(TensorShapeProto { dim }) }),
        }),
    }
}

fn node(op: &str, ins: &[&str], outs: &[&str], attrs: Vec<AttributeProto>) -> NodeProto {
    NodeProto {
        input: ins.iter().map(|s| s.to_string()).collect(),
        output: outs.iter().map(|s| s.to_string()).collect(),
        name: format!("{op}_{}", outs[0]),
        op_type: op.into(),
        attribute: attrs,
    }
}

fn ints(name: &str, v: &[i64]) -> AttributeProto {
    AttributeProto { name: name.into(), i: 0, ints: v.to_vec(), r#type: 7 }
}
fn int(name: &str, v: i64) -> AttributeProto {
    AttributeProto { name: name.into(), i: v, ints: vec![], r#type: 2 }
}
fn scalar(name: &str, v: f32) -> TensorProto {
    TensorProto { dims: vec![], data_type: FLOAT, float_data: vec![v], name: name.into() }
}

fn write_model(path: &Path, graph: GraphProto) {
    let m = ModelProto {
        ir_version: 8,
        producer_name: "sim-segment-test".into(),
        graph: Some(graph),
        opset_import: vec![OperatorSetIdProto { domain: String::new(), version: 13 }],
    };
    std::fs::write(path, m.encode_to_vec()).expect("write model");
}

fn tmp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sim-segment-onnx-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("tmp dir");
    d
}

/// Initialise ort from ORT_DYLIB_PATH or the workspace's bundled library.
fn ensure_dylib() {
    let p =
        Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../.local/ort/onnxruntime/capi/libonnxruntime.so.1.31.1"));
    sim_segment::onnx::environment_from(Some(p)).expect("onnx runtime environment (set ORT_DYLIB_PATH)");
}

fn grad_image(w: u32, h: u32) -> Image {
    // Every channel of pixel (x, y) = x, so the channel mean is the column index.
    let mut d = Vec::new();
    for _y in 0..h {
        for x in 0..w {
            d.extend([x as u8; 3]);
        }
    }
    Image::from_bgr(w, h, d).expect("image")
}

#[test]
fn onnx_clickmap_and_prompt_models() {
    ensure_dylib();
    let (w, h) = (64u32, 48u32);
    let dir = tmp_dir("models");
    // Click-map model.
    let g = GraphProto {
        name: "clickmap".into(),
        node: vec![
            node("Split", &["clicks"], &["pos", "neg"], vec![int("axis", 1)]),
            node("Sub", &["pos", "neg"], &["d"], vec![]),
            node("Mul", &["prev_mask", "zero"], &["pm0"], vec![]),
            node("ReduceMean", &["image"], &["im1"], vec![ints("axes", &[1]), int("keepdims", 1)]),
            node("Mul", &["im1", "zero"], &["im0"], vec![]),
            node("Add", &["d", "pm0"], &["a"], vec![]),
            node("Add", &["a", "im0"], &["logits"], vec![]),
        ],
        initializer: vec![scalar("zero", 0.0)],
        input: vec![
            vi("image", &[D::N(1), D::N(3), D::N(h as i64), D::N(w as i64)]),
            vi("clicks", &[D::N(1), D::N(2), D::N(h as i64), D::N(w as i64)]),
            vi("prev_mask", &[D::N(1), D::N(1), D::N(h as i64), D::N(w as i64)]),
        ],
        output: vec![vi("logits", &[D::N(1), D::N(1), D::N(h as i64), D::N(w as i64)])],
    };
    write_model(&dir.join("clickmap.onnx"), g);
    let manifest = format!(
        r#"{{"kind":"click_map","model":"clickmap.onnx","input_size":[{h},{w}],"mean":[0.5,0.5,0.5],"std":[0.25,0.25,0.25],
        "inputs":{{"image":"image","clicks":"clicks","prev_mask":"prev_mask"}},"outputs":{{"logits":"logits"}},
        "click_encoding":"disk","radius":5.0,"threshold":0.0}}"#
    );
    std::fs::write(dir.join("clickmap.json"), manifest).expect("manifest");
    let seg = ClickMapSegmenter::load(&dir.join("clickmap.json")).expect("load clickmap");
    let img = grad_image(w, h);
    let seeds = [Seed::pos(20, 20), Seed::pos(24, 22), Seed::neg(28, 22)];
    let out = seg.segment(&SegmentInput::new(&img, &seeds)).expect("run clickmap");
    for y in 0..h {
        for x in 0..w {
            let d = |s: &Seed| ((x as f32 - s.x as f32).powi(2) + (y as f32 - s.y as f32).powi(2)).sqrt() <= 5.0;
            let pos = seeds.iter().filter(|s| s.is_positive()).any(d);
            let neg = seeds.iter().filter(|s| !s.is_positive()).any(d);
            assert_eq!(out.mask.get(x, y), pos && !neg, "clickmap pixel ({x},{y})");
        }
    }

    // SAM-style prompt model: encoder emb = channel mean (= column index with mean 0, std 1/255),
    // decoder logits = emb - mean over all point coordinates.
    let s = (w as i64, h as i64);
    let enc = GraphProto {
        name: "encoder".into(),
        node: vec![node("ReduceMean", &["image"], &["emb"], vec![ints("axes", &[1]), int("keepdims", 1)])],
        initializer: vec![],
        input: vec![vi("image", &[D::N(1), D::N(3), D::N(s.1), D::N(s.0)])],
        output: vec![vi("emb", &[D::N(1), D::N(1), D::N(s.1), D::N(s.0)])],
    };
    write_model(&dir.join("enc.onnx"), enc);
    let dec = GraphProto {
        name: "decoder".into(),
        node: vec![
            node("ReduceMean", &["point_coords"], &["pc"], vec![ints("axes", &[1, 2]), int("keepdims", 1)]),
            node("ReduceMean", &["point_labels"], &["pl"], vec![ints("axes", &[1]), int("keepdims", 1)]),
            node("Mul", &["pl", "zero"], &["pl0"], vec![]),
            node("Sub", &["emb", "pc"], &["t"], vec![]),
            node("Add", &["t", "pl0"], &["masks"], vec![]),
        ],
        initializer: vec![scalar("zero", 0.0)],
        input: vec![
            vi("emb", &[D::N(1), D::N(1), D::N(s.1), D::N(s.0)]),
            vi("point_coords", &[D::N(1), D::P("N"), D::N(2)]),
            vi("point_labels", &[D::N(1), D::P("N")]),
        ],
        output: vec![vi("masks", &[D::N(1), D::N(1), D::N(s.1), D::N(s.0)])],
    };
    write_model(&dir.join("dec.onnx"), dec);
    let std = 1.0 / 255.0;
    let manifest = format!(
        r#"{{"kind":"prompt","encoder":"enc.onnx","decoder":"dec.onnx","input_size":[{h},{w}],"mean":[0,0,0],"std":[{std},{std},{std}],
        "inputs":{{"image":"image","embeddings":"emb","point_coords":"point_coords","point_labels":"point_labels"}},
        "outputs":{{"embeddings":"emb","masks":"masks"}},"threshold":0.0}}"#
    );
    std::fs::write(dir.join("prompt.json"), manifest).expect("manifest");
    let seg = PromptSegmenter::load(&dir.join("prompt.json")).expect("load prompt");
    for (round, seeds) in [vec![Seed::pos(20, 20)], vec![Seed::pos(20, 20), Seed::neg(30, 10)]].iter().enumerate() {
        let out = seg.segment(&SegmentInput::new(&img, seeds)).expect("run prompt");
        let c: f32 = seeds.iter().map(|s| (s.x + s.y) as f32).sum::<f32>() / (2 * seeds.len()) as f32;
        for y in 0..h {
            for x in 0..w {
                assert_eq!(out.mask.get(x, y), x as f32 > c + 1e-3, "prompt round {round} pixel ({x},{y}) c={c}");
            }
        }
    }
    assert_eq!(seg.encoder_runs(), 1, "encoder output is cached by image hash");
    let _ = std::fs::remove_dir_all(&dir);
}
