//! Spatial anchors and device localization (thesis Ch. 4-5), free of gRPC so
//! it can be tested on rendered scenes:
//!
//! * [`anchor`]: anchors from RGB-D or posed images (Eq. 4.2, `A = SSL_A(I_r, D^{c_r}, T_{c_r}^{m_r})`);
//! * [`view`]: query views: pinhole images, rigs, panoramas as cubemap rigs (§5.3.1);
//! * [`retrieval`]: VLAD over a vocabulary trained on a map's own anchors (§5.2);
//! * [`solve`]: single-shot (Eq. 4.4) and multi-shot (Eq. 5.2-5.3) localization
//!   with adaptive anchor matching;
//! * [`check`]: self-checks of a localized pose (the focal length the matches support);
//! * [`hint`]: the position hint by visibility of the anchors' points;
//! * [`align`]: the alignment of a device map (Eq. 4.3, implemented once in
//!   [`sim_geometry::frames`]) and its recomputation after a loop closure (§4.3).
//!
//! The pipeline is the `tum_eval` protocol of `sim-features`: ORB / RootSIFT /
//! XFeat features, a VLAD retrieval over a vocabulary trained on the map's own
//! anchors (the vocabulary-free hashed bag of words stored with each anchor is
//! the fallback for maps too small to train on; ranking never sees ground
//! truth), joint matching of the top anchors (default 3), P3P / gP3P
//! LO-RANSAC + LM refinement (`sim-pose`). LOCALIZED needs at least 30
//! matches, 20 inliers, an inlier ratio of 0.1, an inlier RMS of at most
//! 1.5 px (2 px RANSAC threshold) and non-degenerate geometry ([`SolveOptions`]).
//!
//! Frames follow `sim_geometry::frames`: `Transform<A, B>` maps `B` into `A`
//! (thesis `T_B^A`). Frame names that come from data (an anchor's stored pose)
//! travel as strings next to the typed transforms.

pub mod align;
pub mod anchor;
pub mod check;
mod error;
pub mod extract;
pub mod hint;
pub mod image;
pub mod retrieval;
pub mod solve;
pub mod view;

pub use align::{AnchorObservation, Placement, Recomputed, recompute};
pub use anchor::{BuiltAnchor, MIN_ANCHOR_POINTS, PosedImage, RgbdView, select_keyframes};
pub use check::FocalCheck;
pub use error::Error;
pub use extract::{Extractors, FeatureType, ModelPaths};
pub use hint::{HintReport, PositionHint, visible_from};
pub use image::{DepthEncoding, DepthImage, EncodedImage};
pub use retrieval::{Indexes, Retriever};
pub use sim_features::ImageFormat;
pub use solve::{
    CandidateAnchor, Failure, Matcher, QueryView, Solution, SolveOptions, solve, solve_matching, solve_with,
};

sim_geometry::frame!(
    /// The frame of a query's views (`rig_from_camera`): the query camera for
    /// SSL, the device map `m_q` for a rig, the panorama centre for a panorama.
    pub Rig = "rig",
);

/// The vision engine: the feature extractors plus the pixel budget of decoded images.
#[derive(Debug)]
pub struct Engine {
    pub extractors: Extractors,
    /// Largest decoded image, pixels (larger ones are [`Error::TooLarge`]).
    pub max_pixels: u64,
}

impl Engine {
    pub fn new(extractors: Extractors, max_pixels: u64) -> Self {
        Self { extractors, max_pixels }
    }
}
