//! Anchor blob and vocabulary serialization; VLAD / hashed-BoW retrieval on synthetic data.

use proptest::prelude::*;
use sim_features::{
    AnchorFeatures, BlobError, DescriptorEncoding, Descriptors, FeatureKind, Features, GlobalEncoder, HashedBow,
    Keypoint, Retrieval, Vocabulary,
};

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

fn kp(i: usize) -> Keypoint {
    Keypoint { x: i as f32 * 1.5, y: 3.0, size: 7.0, angle: 12.5, response: 0.01, octave: i as i32 }
}

fn unit_rows(rng: &mut Rng, n: usize, dim: usize) -> Vec<f32> {
    let mut v: Vec<f32> = (0..n * dim).map(|_| rng.unit()).collect();
    for r in v.chunks_exact_mut(dim) {
        let s = r.iter().map(|x| x * x).sum::<f32>().sqrt();
        r.iter_mut().for_each(|x| *x /= s);
    }
    v
}

fn anchor(kind: FeatureKind, n: usize, seed: u64) -> AnchorFeatures {
    let mut rng = Rng(seed | 1);
    let descriptors = if kind.is_binary() {
        Descriptors::Binary((0..n).map(|_| std::array::from_fn(|_| rng.next() as u8)).collect())
    } else {
        Descriptors::Float(unit_rows(&mut rng, n, kind.descriptor_dim()), kind.descriptor_dim())
    };
    let f = Features { kind, keypoints: (0..n).map(kp).collect(), descriptors };
    let pts = (0..n).map(|i| [i as f32, -1.0, 2.5]).collect();
    AnchorFeatures::new(f, pts, 640, 480).expect("valid anchor")
}

#[test]
fn anchor_round_trip_all_kinds() {
    for kind in [FeatureKind::Orb, FeatureKind::Sift, FeatureKind::RootSift, FeatureKind::XFeat] {
        let a = anchor(kind, 50, 3);
        let b = a.to_bytes(DescriptorEncoding::F32);
        assert_eq!(AnchorFeatures::from_bytes(&b).as_ref(), Ok(&a));
        if !kind.is_binary() {
            let q = AnchorFeatures::from_bytes(&a.to_bytes(DescriptorEncoding::I8)).expect("i8");
            assert_eq!((q.keypoints.clone(), q.points.clone()), (a.keypoints.clone(), a.points.clone()));
            let (Descriptors::Float(x, _), Descriptors::Float(y, _)) = (&q.descriptors, &a.descriptors) else {
                panic!()
            };
            assert!(x.iter().zip(y).all(|(p, r)| (p - r).abs() <= 0.5 / 127.0 + 1e-6));
        }
    }
    let empty = anchor(FeatureKind::Orb, 0, 1);
    assert_eq!(AnchorFeatures::from_bytes(&empty.to_bytes(DescriptorEncoding::Binary)), Ok(empty));
}

#[test]
fn anchor_rejects_corruption() {
    let b = anchor(FeatureKind::Orb, 20, 9).to_bytes(DescriptorEncoding::Binary);
    assert!(matches!(AnchorFeatures::from_bytes(&b[..b.len() - 1]), Err(BlobError::Truncated { .. })));
    assert!(matches!(AnchorFeatures::from_bytes(&b[..10]), Err(BlobError::Truncated { .. })));
    assert_eq!(AnchorFeatures::from_bytes(b"NOPE0000"), Err(BlobError::BadMagic));
    let mut v = b.clone();
    v[4] = 9;
    assert_eq!(AnchorFeatures::from_bytes(&v), Err(BlobError::UnsupportedVersion(9)));
    let mut flipped = b.clone();
    flipped[100] ^= 0x10;
    assert_eq!(AnchorFeatures::from_bytes(&flipped), Err(BlobError::Checksum));
    let mut longer = b.clone();
    longer.push(0);
    assert!(AnchorFeatures::from_bytes(&longer).is_err());
    // Mismatched lengths are refused at construction.
    let f = Features { kind: FeatureKind::Orb, keypoints: vec![kp(0)], descriptors: Descriptors::Binary(vec![]) };
    assert!(AnchorFeatures::new(f, vec![[0.0; 3]], 1, 1).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let _ = AnchorFeatures::from_bytes(&bytes);
        let _ = Vocabulary::from_bytes(&bytes);
    }

    #[test]
    fn single_bit_flips_are_detected(seed in 1u64..1000, at in 0usize..10_000, bit in 0u8..8) {
        let b = anchor(FeatureKind::XFeat, 5, seed).to_bytes(DescriptorEncoding::I8);
        let mut c = b.clone();
        let i = at % c.len();
        c[i] ^= 1 << bit;
        prop_assert!(AnchorFeatures::from_bytes(&c).is_err());
    }
}

/// Synthetic "places": each place draws descriptors around its own 8 of 64 latent words.
fn place_descriptors(words: &[f32], dim: usize, place: usize, n: usize, rng: &mut Rng) -> Descriptors {
    let mut v = Vec::with_capacity(n * dim);
    for _ in 0..n {
        let w = (place * 8 + (rng.next() % 8) as usize) % 64;
        let mut row: Vec<f32> = words[w * dim..(w + 1) * dim].iter().map(|c| c + 0.15 * (rng.unit() - 0.5)).collect();
        let s = row.iter().map(|x| x * x).sum::<f32>().sqrt();
        row.iter_mut().for_each(|x| *x /= s);
        v.extend(row);
    }
    Descriptors::Float(v, dim)
}

#[test]
fn vlad_ranks_the_right_anchor_first() {
    let dim = 64;
    let mut rng = Rng(42);
    let words = unit_rows(&mut rng, 64, dim);
    let anchors: Vec<Descriptors> = (0..8).map(|p| place_descriptors(&words, dim, p, 300, &mut rng)).collect();
    let refs: Vec<&Descriptors> = anchors.iter().collect();
    let voc = Vocabulary::train(FeatureKind::XFeat, &refs, 32, 10, 1).expect("train");
    assert_eq!(voc.k(), 32);
    let voc2 = Vocabulary::from_bytes(&voc.to_bytes()).expect("vocabulary round trip");
    assert_eq!(voc2.id(), voc.id());
    let mut vb = voc.to_bytes();
    vb[30] ^= 1;
    assert_eq!(Vocabulary::from_bytes(&vb), Err(BlobError::Checksum));
    for enc in [GlobalEncoder::Vlad(voc2), GlobalEncoder::Hashed(HashedBow::new(FeatureKind::XFeat))] {
        let db: Vec<(usize, _)> =
            anchors.iter().enumerate().map(|(i, d)| (i, enc.encode(d).expect("encode"))).collect();
        for p in 0..8 {
            let q = enc.encode(&place_descriptors(&words, dim, p, 200, &mut rng)).expect("encode");
            let ranked = Retrieval::rank(&q, &db, 3);
            assert_eq!(ranked.len(), 3);
            assert_eq!(ranked[0].0, p, "{enc:?} place {p}: {ranked:?}");
            assert!(ranked[0].1 >= ranked[1].1);
        }
    }
}

#[test]
fn binary_vocabulary_and_incompatible_globals() {
    let a = anchor(FeatureKind::Orb, 200, 5);
    let voc = Vocabulary::train(FeatureKind::Orb, &[&a.descriptors], 16, 5, 3).expect("train");
    let g = GlobalEncoder::Vlad(voc.clone()).encode(&a.descriptors).expect("vlad");
    assert_eq!(g.data.len(), 16 * 256);
    assert!((g.data.iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-4);
    let h = GlobalEncoder::Hashed(HashedBow::new(FeatureKind::Orb)).encode(&a.descriptors).expect("bow");
    assert!(Retrieval::rank(&g, &[(0, h)], 5).is_empty(), "different encoders are not compared");
    assert!(voc.vlad(&Descriptors::Float(vec![0.0; 128], 128)).is_err());
    assert!(Vocabulary::from_bytes(&voc.to_bytes()).is_ok());
}
