//! Image retrieval among a map's anchors (thesis §5.2: the bag-of-words
//! vectors `V_{qi}`, `V_{rj}` compared to pick the anchors to match): VLAD (Jegou et al., CVPR 2010, with
//! the power-law + intra-normalisation of Arandjelovic & Zisserman, CVPR 2013)
//! over a k-means vocabulary trained on the map's own anchor descriptors, as
//! the issue asks ("trained on the site's own anchors"); cosine similarity
//! ranks the anchors (`s = v_q . v_a / (|v_q| |v_a|)`).
//!
//! The vocabulary lives in memory, one per (map, feature type), trained
//! deterministically (anchors sorted by name, fixed seed) so every replica
//! builds the same one from the same anchors. It is retrained when the map
//! has grown by more than [`RETRAIN_GROWTH`] since the last training; anchors
//! added in between are encoded with the current vocabulary (VLAD stays valid
//! for images the vocabulary was not trained on). Anchor VLADs are cached by
//! (anchor name, version, vocabulary id). With fewer than two anchors, or too
//! few descriptors to train, the vocabulary-free hashed bag of words stored
//! with each anchor is used instead.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use sim_features::retrieval::GlobalKind;
use sim_features::{Descriptors, GlobalDescriptor, Retrieval, Vocabulary};

use crate::Error;
use crate::anchor::global_descriptor;
use crate::extract::FeatureType;
use crate::solve::CandidateAnchor;

/// Clusters of the vocabulary (as the `tum_eval` library protocol).
pub const VOCABULARY_K: usize = 32;
/// Lloyd iterations of the k-means training.
const KMEANS_ITERATIONS: usize = 15;
/// Seed of the k-means++ initialisation (fixed: deterministic vocabularies).
const KMEANS_SEED: u64 = 7;
/// Retrain when the map has this many times more anchors than at training.
pub const RETRAIN_GROWTH: f64 = 1.25;
/// Fewest training descriptors per cluster.
const MIN_PER_CLUSTER: usize = 20;

/// How the anchors of one solve are ranked.
#[derive(Debug, Clone)]
pub struct Retriever {
    vocab: Option<(Arc<Vocabulary>, u64)>,
    /// One global descriptor per candidate anchor (same order), or empty for
    /// the hashed fallback, which uses each anchor's stored descriptor.
    globals: Vec<GlobalDescriptor>,
}

impl Retriever {
    /// Ranks with the hashed bag of words stored with each anchor.
    pub fn hashed() -> Self {
        Self { vocab: None, globals: Vec::new() }
    }

    /// VLAD under `vocab` with the anchors' VLADs already computed (`globals[i]` for `anchors[i]`).
    fn vlad(vocab: Arc<Vocabulary>, globals: Vec<GlobalDescriptor>) -> Self {
        let id = vocab.id();
        Self { vocab: Some((vocab, id)), globals }
    }

    /// Trains a vocabulary on `anchors` and encodes them (tests and one-off use;
    /// a server keeps vocabularies in an [`Indexes`] cache). Falls back to
    /// the hashed descriptors when there is too little to train on.
    pub fn train(anchors: &[Arc<CandidateAnchor>]) -> Result<Self, Error> {
        let Some(vocab) = train_vocabulary(anchors)? else { return Ok(Self::hashed()) };
        let id = vocab.id();
        let globals = anchors.iter().map(|a| encode(&vocab, id, &a.features.descriptors)).collect::<Result<_, _>>()?;
        Ok(Self::vlad(Arc::new(vocab), globals))
    }

    /// The `k` best anchors for a query descriptor set, best first, as indices into `anchors`.
    pub fn rank(
        &self,
        query: &Descriptors,
        kind: sim_features::FeatureKind,
        anchors: &[Arc<CandidateAnchor>],
        k: usize,
    ) -> Result<Vec<usize>, Error> {
        let (g, globals): (GlobalDescriptor, Vec<(usize, GlobalDescriptor)>) = match &self.vocab {
            Some((v, id)) => (encode(v, *id, query)?, self.globals.iter().cloned().enumerate().collect()),
            None => (
                global_descriptor(query, kind)?,
                anchors.iter().enumerate().map(|(i, a)| (i, a.global.clone())).collect(),
            ),
        };
        Ok(Retrieval::rank(&g, &globals, k).into_iter().map(|(i, _)| i).collect())
    }
}

/// VLAD of `d` under `vocab` (whose [`Vocabulary::id`] is `id`).
fn encode(vocab: &Vocabulary, id: u64, d: &Descriptors) -> Result<GlobalDescriptor, Error> {
    let data = vocab.vlad(d).map_err(|e| Error::feature("vlad", e))?;
    Ok(GlobalDescriptor { kind: GlobalKind::Vlad { vocabulary: id }, data })
}

/// k-means vocabulary over the descriptors of `anchors` (sorted by name for
/// determinism); `None` when fewer than two anchors or too few descriptors.
fn train_vocabulary(anchors: &[Arc<CandidateAnchor>]) -> Result<Option<Vocabulary>, Error> {
    if anchors.len() < 2 {
        return Ok(None);
    }
    let mut sorted: Vec<&Arc<CandidateAnchor>> = anchors.iter().collect();
    sorted.sort_by(|a, b| a.name.cmp(&b.name));
    let total: usize = sorted.iter().map(|a| a.features.descriptors.len()).sum();
    let k = VOCABULARY_K.min(total / MIN_PER_CLUSTER);
    if k < 2 {
        return Ok(None);
    }
    let kind = sorted[0].features.kind;
    let sets: Vec<&Descriptors> =
        sorted.iter().filter(|a| a.features.kind == kind).map(|a| &a.features.descriptors).collect();
    let t = std::time::Instant::now();
    let v = Vocabulary::train(kind, &sets, k, KMEANS_ITERATIONS, KMEANS_SEED)
        .map_err(|e| Error::feature("vocabulary", e))?;
    tracing::info!(
        anchors = sets.len(),
        descriptors = total,
        k,
        ms = t.elapsed().as_secs_f64() * 1e3,
        "trained retrieval vocabulary"
    );
    Ok(Some(v))
}

/// One map's vocabulary and the VLADs computed under it.
#[derive(Debug)]
struct MapIndex {
    vocab: Arc<Vocabulary>,
    id: u64,
    trained_on: usize,
    vlads: HashMap<(String, i64), GlobalDescriptor>,
}

/// One map's slot: locked while training so a vocabulary is trained once.
type Slot = Arc<Mutex<Option<MapIndex>>>;

/// A process's vocabularies, one per (map, feature type).
#[derive(Debug, Default)]
pub struct Indexes {
    maps: Mutex<HashMap<(String, FeatureType), Slot>>,
}

impl Indexes {
    /// The retriever for `anchors` of `map` (blocking: may train a vocabulary).
    pub fn retriever(&self, map: &str, ft: FeatureType, anchors: &[Arc<CandidateAnchor>]) -> Result<Retriever, Error> {
        let slot = {
            let mut m = self.maps.lock().map_err(|_| Error::Internal("index lock poisoned".into()))?;
            m.entry((map.to_string(), ft)).or_default().clone()
        };
        // One training at a time per map; other maps are not blocked.
        let mut idx = slot.lock().map_err(|_| Error::Internal("index lock poisoned".into()))?;
        let stale = idx.as_ref().is_none_or(|i| anchors.len() as f64 > i.trained_on as f64 * RETRAIN_GROWTH);
        if stale {
            match train_vocabulary(anchors)? {
                Some(v) => {
                    *idx = Some(MapIndex {
                        id: v.id(),
                        vocab: Arc::new(v),
                        trained_on: anchors.len(),
                        vlads: HashMap::new(),
                    })
                }
                None if idx.is_none() => return Ok(Retriever::hashed()),
                None => {}
            }
        }
        let Some(i) = idx.as_mut() else { return Ok(Retriever::hashed()) };
        let mut globals = Vec::with_capacity(anchors.len());
        for a in anchors {
            let key = (a.name.clone(), a.version);
            let g = match i.vlads.get(&key) {
                Some(g) => g.clone(),
                None => {
                    let g = encode(&i.vocab, i.id, &a.features.descriptors)?;
                    i.vlads.insert(key, g.clone());
                    g
                }
            };
            globals.push(g);
        }
        // Forget VLADs of anchors no longer listed (deleted or older versions).
        if i.vlads.len() > 2 * anchors.len() + 16 {
            let live: std::collections::HashSet<(String, i64)> =
                anchors.iter().map(|a| (a.name.clone(), a.version)).collect();
            i.vlads.retain(|k, _| live.contains(k));
        }
        Ok(Retriever::vlad(i.vocab.clone(), globals))
    }
}
