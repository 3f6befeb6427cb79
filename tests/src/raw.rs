//! Calling any method of the API with raw protobuf bytes (a pass-through
//! codec), and building requests from the descriptor set: what the policy
//! matrix and the bad-input sweep need to walk every RPC generically.

use std::time::Duration;

use bytes::{Buf, BufMut, Bytes};
use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FileDescriptorSet};
use tonic::codec::{Codec, DecodeBuf, Decoder, EncodeBuf, Encoder};
use tonic::transport::Channel;
use tonic::{Code, Status};

/// Messages as bytes, unchanged.
#[derive(Debug, Clone, Copy, Default)]
pub struct RawCodec;

impl Codec for RawCodec {
    type Encode = Bytes;
    type Decode = Bytes;
    type Encoder = RawCodec;
    type Decoder = RawCodec;
    fn encoder(&mut self) -> Self::Encoder {
        RawCodec
    }
    fn decoder(&mut self) -> Self::Decoder {
        RawCodec
    }
}

impl Encoder for RawCodec {
    type Item = Bytes;
    type Error = Status;
    fn encode(&mut self, item: Bytes, dst: &mut EncodeBuf<'_>) -> Result<(), Status> {
        dst.put(item);
        Ok(())
    }
}

impl Decoder for RawCodec {
    type Item = Bytes;
    type Error = Status;
    fn decode(&mut self, src: &mut DecodeBuf<'_>) -> Result<Option<Bytes>, Status> {
        Ok(Some(src.copy_to_bytes(src.remaining())))
    }
}

/// What a call ended with: OK (the response stream ended cleanly) or a status.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub code: Code,
    pub message: String,
}

/// Calls `/{service}/{method}` with `messages` (one for unary calls), as a
/// stream whatever the method's kind; waits at most `wait`. A hang is
/// reported as `DEADLINE_EXCEEDED` with message "hang".
pub async fn call(
    channel: &Channel,
    token: Option<&str>,
    service: &str,
    method: &str,
    messages: Vec<Bytes>,
    wait: Duration,
) -> Outcome {
    let path = format!("/{service}/{method}");
    let run = async {
        let mut grpc = tonic::client::Grpc::new(channel.clone());
        grpc.ready().await.map_err(|e| Status::unavailable(e.to_string()))?;
        let mut req = tonic::Request::new(tokio_stream::iter(messages));
        if let Some(t) = token {
            req.metadata_mut().insert("authorization", format!("Bearer {t}").parse().expect("ascii token"));
        }
        let path = http::uri::PathAndQuery::try_from(path).map_err(|e| Status::internal(e.to_string()))?;
        let resp = grpc.streaming(req, path, RawCodec).await?;
        // To the end: a stream's own status (a refused session hello) counts.
        let mut stream = resp.into_inner();
        while stream.message().await?.is_some() {}
        Ok::<(), Status>(())
    };
    match tokio::time::timeout(wait, run).await {
        Ok(Ok(())) => Outcome { code: Code::Ok, message: String::new() },
        Ok(Err(s)) => Outcome { code: s.code(), message: s.message().to_string() },
        Err(_) => Outcome { code: Code::DeadlineExceeded, message: "hang".into() },
    }
}

/// One RPC of the API.
#[derive(Debug, Clone)]
pub struct Rpc {
    pub service: String,
    pub method: String,
    /// Fully qualified input type without the leading dot (`sim.v1.GetSiteRequest`).
    pub input: String,
    pub client_streaming: bool,
}

/// The API's descriptor set.
pub fn descriptors() -> FileDescriptorSet {
    FileDescriptorSet::decode(sim_proto::FILE_DESCRIPTOR_SET).expect("descriptor set")
}

/// Every RPC of every `sim.v1` service.
pub fn rpcs() -> Vec<Rpc> {
    let mut out = Vec::new();
    for file in descriptors().file {
        for svc in &file.service {
            for m in &svc.method {
                out.push(Rpc {
                    service: format!("{}.{}", file.package(), svc.name()),
                    method: m.name().to_string(),
                    input: m.input_type().trim_start_matches('.').to_string(),
                    client_streaming: m.client_streaming(),
                });
            }
        }
    }
    out
}

/// The message type `full_name` (`sim.v1.Site`).
pub fn message<'a>(set: &'a FileDescriptorSet, full_name: &str) -> Option<&'a DescriptorProto> {
    set.file.iter().find_map(|f| {
        let prefix = format!("{}.", f.package());
        let short = full_name.strip_prefix(&prefix)?;
        f.message_type.iter().find(|m| m.name() == short)
    })
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A length-delimited field `number` holding `bytes`.
pub fn len_field(number: i32, bytes: &[u8], out: &mut Vec<u8>) {
    varint(((number as u64) << 3) | 2, out);
    varint(bytes.len() as u64, out);
    out.extend_from_slice(bytes);
}

/// A varint field.
pub fn varint_field(number: i32, v: u64, out: &mut Vec<u8>) {
    varint((number as u64) << 3, out);
    varint(v, out);
}

/// A request of type `input` whose string fields that name resources point
/// into site `site` (`name`/`parent` by the method's resource, `map`,
/// `inspection`, ... by their own name), descending into message fields up to
/// `depth` levels. Enum fields get 1 (the first real value).
pub fn request_in_site(set: &FileDescriptorSet, method: &str, input: &str, site: &str, depth: u32) -> Vec<u8> {
    let mut out = Vec::new();
    let Some(msg) = message(set, input) else { return out };
    let resource = resource_of(method);
    for f in &msg.field {
        let n = f.number();
        match f.r#type() {
            Type::String => {
                let v = match f.name() {
                    "name" => resource_name(&resource, site, false),
                    "parent" => resource_name(&resource, site, true),
                    other => field_resource(other, site),
                };
                if let Some(v) = v {
                    len_field(n, v.as_bytes(), &mut out);
                }
            }
            Type::Enum if f.label() != Label::Repeated => varint_field(n, 1, &mut out),
            Type::Message if depth > 0 => {
                let ty = f.type_name().trim_start_matches('.');
                if ty.starts_with("google.") {
                    continue;
                }
                let inner = request_in_site(set, method, ty, site, depth - 1);
                len_field(n, &inner, &mut out);
            }
            _ => {}
        }
    }
    out
}

/// The resource a method is about: `GetSite` -> `Site`, `ListAnnotations` -> `Annotation`.
fn resource_of(method: &str) -> String {
    for p in ["BatchCreate", "Create", "Get", "List", "Update", "Delete", "Upload", "Download"] {
        if let Some(r) = method.strip_prefix(p) {
            let r = r.strip_suffix("Record").unwrap_or(r);
            let r = r.strip_suffix("Asset").unwrap_or(r);
            let r = if p == "List" || p == "BatchCreate" { r.strip_suffix('s').unwrap_or(r) } else { r };
            return r.to_string();
        }
    }
    method.to_string()
}

fn pattern(resource: &str, site: &str) -> Option<(String, String)> {
    let s = format!("sites/{site}");
    let (parent, name) = match resource {
        "Site" => (String::new(), s.clone()),
        "Structure" => (s.clone(), format!("{s}/structures/st")),
        "Element" => (format!("{s}/structures/st"), format!("{s}/structures/st/elements/el")),
        "Map" => (s.clone(), format!("{s}/maps/m")),
        "Anchor" => (format!("{s}/maps/m"), format!("{s}/maps/m/anchors/a")),
        "Panorama" => (format!("{s}/maps/m"), format!("{s}/maps/m/panoramas/p")),
        "Inspection" => (s.clone(), format!("{s}/inspections/i")),
        "Annotation" => (format!("{s}/inspections/i"), format!("{s}/inspections/i/annotations/n")),
        "Alignment" => (s.clone(), format!("{s}/alignments/al")),
        _ => return None,
    };
    Some((parent, name))
}

fn resource_name(resource: &str, site: &str, parent: bool) -> Option<String> {
    let (p, n) = pattern(resource, site).unwrap_or((format!("sites/{site}"), format!("sites/{site}")));
    Some(if parent { p } else { n })
}

/// A string field named like a resource (`map`, `inspection`, `site`, ...).
fn field_resource(field: &str, site: &str) -> Option<String> {
    let resource = match field {
        "site" => "Site",
        "structure" => "Structure",
        "map" | "map_name" => "Map",
        "anchor" => "Anchor",
        "panorama" => "Panorama",
        "inspection" => "Inspection",
        "annotation" => "Annotation",
        "alignment" => "Alignment",
        _ => return None,
    };
    pattern(resource, site).map(|(_, n)| n)
}
