//! The sampler dimensions every stage draws from, in one place: two stages
//! that must average the same sub-pixel positions read the same dimension,
//! and two draws that must be independent never share one.
//!
//! A [`Sampler`](crate::math::sampler::Sampler) is seeded per (seed, frame,
//! pixel); sample index `i` and dimension `d` give one 2D point of a Sobol'
//! sequence, so a prefix of the indices is stratified on every dimension.
//!
//! | dimension | radiance point, MIS pair `i` | G-buffer, sample `i` |
//! |---|---|---|
//! | 0 | [`PAIR_LIGHT`]: the environment sample | [`ENVIRONMENT_JITTER`]: sub-pixel position of an environment pixel's ray |
//! | 1 | [`PAIR_BSDF`]: the BSDF sample (and the single cosine sample under a constant environment) | |
//! | 2 | [`AREA_JITTER`]: sub-pixel position of the pair's camera ray | [`AREA_JITTER`]: sub-pixel position of a texture or boundary ray |
//!
//! `mis` draws its dimensions in sequence instead
//! ([`SampleStream`](crate::integrate::SampleStream)): the camera jitter,
//! then one (light, BSDF) pair per surface along the mirror path.

/// A radiance point's environment sample of MIS pair `i`.
pub const PAIR_LIGHT: u32 = 0;
/// A radiance point's BSDF sample of MIS pair `i`.
pub const PAIR_BSDF: u32 = 1;
/// Sub-pixel position of the camera ray of pair `i` of an area-sampled
/// radiance point, and of sample `i` of a pixel's texture average and of its
/// boundary rays: all of them average the same positions, so a pixel's
/// texture factor and its radiance cover the same area.
pub const AREA_JITTER: u32 = 2;
/// Sub-pixel position of sample `i` of an environment pixel (the G-buffer).
pub const ENVIRONMENT_JITTER: u32 = 0;
