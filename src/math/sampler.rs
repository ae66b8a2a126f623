//! Sample generators: the Owen-scrambled Sobol sampler used for all
//! integration dimensions, and a small PCG random generator for the places
//! that need plain independent numbers (tests, jitter of seeds).
//!
//! The sampler follows Burley 2020, "Practical Hash-based Owen Scrambling":
//! each 2D dimension pair is the (0,2)-sequence (van der Corput, Sobol dim 2)
//! with hash-based nested uniform scrambling of both coordinates and of the
//! sample index. Every (seed, frame, pixel, dimension) gets its own scramble
//! and index shuffle, which pads the 2D pairs into independent-looking higher
//! dimensions. It holds no mutable state, so values do not depend on thread
//! order. This module does not decide which dimension a caller uses for what.

use glam::Vec2;

/// Generator-matrix columns of Sobol's second dimension (the Pascal matrix
/// mod 2): `v[k]` is XOR-ed in when bit `k` of the index is set.
const SOBOL_DIM1: [u32; 32] = sobol_dim1_directions();

const fn sobol_dim1_directions() -> [u32; 32] {
    let mut v = [0u32; 32];
    v[0] = 1 << 31;
    let mut k = 1;
    while k < 32 {
        v[k] = v[k - 1] ^ (v[k - 1] >> 1);
        k += 1;
    }
    v
}

/// `SOBOL_DIM1` folded a byte at a time: `SOBOL_DIM1_BYTES[b][v]` is the
/// XOR of the columns of the bits set in byte value `v` at byte `b` of the
/// index, so an index costs four lookups instead of a branch per bit (the
/// scrambled indices are full 32-bit words).
const SOBOL_DIM1_BYTES: [[u32; 256]; 4] = sobol_dim1_byte_tables();

const fn sobol_dim1_byte_tables() -> [[u32; 256]; 4] {
    let mut t = [[0u32; 256]; 4];
    let mut b = 0;
    while b < 4 {
        let mut v = 0;
        while v < 256 {
            let mut x = 0u32;
            let mut k = 0;
            while k < 8 {
                if v & (1 << k) != 0 {
                    x ^= SOBOL_DIM1[8 * b + k];
                }
                k += 1;
            }
            t[b][v] = x;
            v += 1;
        }
        b += 1;
    }
    t
}

/// Second Sobol dimension of `index`, as a 0.32 fixed-point fraction.
fn sobol_dim1(index: u32) -> u32 {
    let [b0, b1, b2, b3] = index.to_le_bytes();
    SOBOL_DIM1_BYTES[0][b0 as usize]
        ^ SOBOL_DIM1_BYTES[1][b1 as usize]
        ^ SOBOL_DIM1_BYTES[2][b2 as usize]
        ^ SOBOL_DIM1_BYTES[3][b3 as usize]
}

/// First Sobol dimension (van der Corput in base 2) as a 0.32 fraction.
fn sobol_dim0(index: u32) -> u32 {
    index.reverse_bits()
}

/// Owen scrambling of a 0.32 fraction by a hash: each output bit flips as a
/// function of the more significant bits only (Burley 2020 with the improved
/// Laine-Karras-style constants used by pbrt-v4's `FastOwenScrambler`).
fn nested_uniform_scramble(x: u32, seed: u32) -> u32 {
    let mut v = x.reverse_bits();
    v ^= v.wrapping_mul(0x3d20_adea);
    v = v.wrapping_add(seed);
    v = v.wrapping_mul((seed >> 16) | 1);
    v ^= v.wrapping_mul(0x0552_6c56);
    v ^= v.wrapping_mul(0x53a2_2864);
    v.reverse_bits()
}

/// A 32-bit avalanche mixer (Wellons' "lowbias32").
fn mix32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// Hashes `value` into the running key `key`.
fn hash_combine(key: u32, value: u32) -> u32 {
    mix32(key ^ mix32(value.wrapping_add(0x9e37_79b9)))
}

/// Converts a 0.32 fraction into [0, 1), keeping the 24 bits f32 can hold.
fn to_unit(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Tags that keep the 1D and 2D dimension namespaces apart.
const TAG_1D: u32 = 0x1d1d_1d1d;
const TAG_2D: u32 = 0x2d2d_2d2d;

/// Stateless Owen-scrambled Sobol sampler for one pixel of one frame.
///
/// For any power of two N, samples `0..N` of one dimension form a scrambled
/// (0, log2 N, 2)-net, and so does every aligned block `kN..(k+1)N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sampler {
    key: u32,
}

impl Sampler {
    /// Sampler for `pixel` (any stable pixel id, e.g. `y * width + x`) of
    /// `frame`, decorrelated across `seed`s.
    pub fn new(seed: u32, frame: u32, pixel: u32) -> Self {
        let key = hash_combine(hash_combine(mix32(seed), frame), pixel);
        Self { key }
    }

    /// The 2D point of sample `sample_index` in 2D dimension `dimension`.
    /// 2D dimensions are independent of the 1D ones of [`Self::get_1d`].
    pub fn get_2d(&self, sample_index: u32, dimension: u32) -> Vec2 {
        self.dimension_2d(dimension).get(sample_index)
    }

    /// The scrambles of 2D dimension `dimension`, for drawing many of its
    /// samples without rehashing the key for each.
    pub fn dimension_2d(&self, dimension: u32) -> Dimension2D {
        let key = hash_combine(hash_combine(self.key, TAG_2D), dimension);
        Dimension2D {
            shuffle: mix32(key),
            scramble_x: hash_combine(key, 1),
            scramble_y: hash_combine(key, 2),
        }
    }

    /// The value of sample `sample_index` in 1D dimension `dimension`
    /// (a scrambled, shuffled van der Corput sequence).
    pub fn get_1d(&self, sample_index: u32, dimension: u32) -> f32 {
        let key = hash_combine(hash_combine(self.key, TAG_1D), dimension);
        let index = nested_uniform_scramble(sample_index, mix32(key));
        to_unit(nested_uniform_scramble(
            sobol_dim0(index),
            hash_combine(key, 1),
        ))
    }
}

/// One 2D dimension of a [`Sampler`]: the seeds of its index shuffle and of
/// the scrambles of its two coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dimension2D {
    shuffle: u32,
    scramble_x: u32,
    scramble_y: u32,
}

impl Dimension2D {
    /// The point of sample `sample_index` (equal to [`Sampler::get_2d`]).
    pub fn get(&self, sample_index: u32) -> Vec2 {
        let index = nested_uniform_scramble(sample_index, self.shuffle);
        let x = nested_uniform_scramble(sobol_dim0(index), self.scramble_x);
        let y = nested_uniform_scramble(sobol_dim1(index), self.scramble_y);
        Vec2::new(to_unit(x), to_unit(y))
    }

    /// The points of samples `first..first + out.len()` into `out`, each
    /// equal to [`Self::get`] of its index. Eight at a time: the scrambles
    /// are integer operations on fixed-size arrays, which the compiler
    /// turns into 8-wide vector code (bit reversal included).
    pub fn get_many(&self, first: u32, out: &mut [Vec2]) {
        for (g, chunk) in out.chunks_mut(LANES).enumerate() {
            let start = first.wrapping_add((g * LANES) as u32);
            let sample: [u32; LANES] = std::array::from_fn(|k| start.wrapping_add(k as u32));
            let index = nested_uniform_scramble_lanes(sample, self.shuffle);
            let x = nested_uniform_scramble_lanes(index.map(sobol_dim0), self.scramble_x);
            let y = nested_uniform_scramble_lanes(index.map(sobol_dim1), self.scramble_y);
            for (k, p) in chunk.iter_mut().enumerate() {
                *p = Vec2::new(to_unit(x[k]), to_unit(y[k]));
            }
        }
    }
}

/// Values [`Dimension2D::get_many`] scrambles at once.
const LANES: usize = 8;

/// [`nested_uniform_scramble`] of each lane, with one seed.
fn nested_uniform_scramble_lanes(x: [u32; LANES], seed: u32) -> [u32; LANES] {
    x.map(|v| nested_uniform_scramble(v, seed))
}

/// PCG32 (O'Neill 2014): a small, fast generator with 2^63 selectable
/// streams. For independent random numbers; integration uses [`Sampler`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    state: u64,
    inc: u64,
}

impl Rng {
    const MULT: u64 = 6_364_136_223_846_793_005;

    /// Generator seeded with `seed` on stream `stream`; different streams
    /// with the same seed give unrelated sequences.
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut rng = Self {
            state: 0,
            inc: (stream << 1) | 1,
        };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(seed);
        rng.next_u32();
        rng
    }

    /// Next uniformly distributed 32-bit integer.
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(Self::MULT).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        xorshifted.rotate_right((old >> 59) as u32)
    }

    /// Next uniform float in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        to_unit(self.next_u32())
    }

    /// Next uniform point in [0, 1)^2.
    pub fn next_vec2(&mut self) -> Vec2 {
        let x = self.next_f32();
        Vec2::new(x, self.next_f32())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::chi2::chi2_test;
    use proptest::{prop_assert, prop_assert_eq, proptest};

    fn cell(p: Vec2, nx: u32, ny: u32) -> u32 {
        let x = (p.x * nx as f32) as u32;
        let y = (p.y * ny as f32) as u32;
        y * nx + x
    }

    /// True when each of the `nx * ny` cells holds exactly one of `points`.
    fn one_per_cell(points: &[Vec2], nx: u32, ny: u32) -> bool {
        let mut seen = vec![false; (nx * ny) as usize];
        points.iter().all(|&p| {
            let c = cell(p, nx, ny) as usize;
            !std::mem::replace(&mut seen[c], true)
        })
    }

    /// The bit-by-bit product of the generator matrix with `index`.
    fn sobol_dim1_by_bits(index: u32) -> u32 {
        (0..32)
            .filter(|k| index & (1 << k) != 0)
            .fold(0, |x, k| x ^ SOBOL_DIM1[k])
    }

    #[test]
    fn sobol_dim1_tables_match_the_matrix_product() {
        let mut rng = Rng::new(3, 1);
        let edges = [0u32, 1, 0xff, 0x100, 0xffff_ffff, 0x8000_0000, 0x00ff_ff00];
        for i in edges.into_iter().chain((0..10_000).map(|_| rng.next_u32())) {
            assert_eq!(sobol_dim1(i), sobol_dim1_by_bits(i), "index {i:#x}");
        }
    }

    #[test]
    fn sobol_dim1_matches_reference() {
        // Joe-Kuo dimension 2 in natural order.
        let expect = [0.0, 0.5, 0.75, 0.25, 0.625, 0.125, 0.375, 0.875];
        for (i, e) in expect.iter().enumerate() {
            assert_eq!(sobol_dim1(i as u32) as f64 / 2f64.powi(32), *e);
        }
    }

    #[test]
    fn power_of_four_counts_are_stratified() {
        for pixel in 0..16 {
            let s = Sampler::new(7, 3, pixel);
            for dim in 0..6 {
                for side in [2u32, 4, 8, 16] {
                    let n = side * side;
                    let pts: Vec<Vec2> = (0..n).map(|i| s.get_2d(i, dim)).collect();
                    assert!(one_per_cell(&pts, side, side), "n={n} pixel={pixel}");
                }
            }
        }
    }

    #[test]
    fn zero_two_net_property_for_64_and_aligned_blocks() {
        for pixel in 0..16 {
            let s = Sampler::new(11, 0, pixel);
            for dim in 0..4 {
                for block in 0..4u32 {
                    let pts: Vec<Vec2> = (0..64).map(|i| s.get_2d(block * 64 + i, dim)).collect();
                    for k in 0..=6 {
                        assert!(one_per_cell(&pts, 1 << k, 1 << (6 - k)), "k={k}");
                    }
                }
            }
        }
    }

    #[test]
    fn one_d_prefixes_are_stratified() {
        let s = Sampler::new(1, 2, 3);
        for dim in 0..8 {
            for n in [2u32, 16, 256] {
                let pts: Vec<Vec2> = (0..n).map(|i| Vec2::new(s.get_1d(i, dim), 0.0)).collect();
                assert!(one_per_cell(&pts, n, 1), "dim={dim} n={n}");
            }
        }
    }

    #[test]
    fn uniform_across_pixels_chi2() {
        // One sample per pixel over many pixels must look uniform.
        let side = 16u32;
        let mut obs = vec![0.0f64; (side * side) as usize];
        let mut obs1 = vec![0.0f64; (side * side) as usize];
        for pixel in 0..20_000 {
            let s = Sampler::new(5, 1, pixel);
            obs[cell(s.get_2d(3, 2), side, side) as usize] += 1.0;
            let u1 = Vec2::new(s.get_1d(0, 0), s.get_1d(0, 1));
            obs1[cell(u1, side, side) as usize] += 1.0;
        }
        let exp = vec![20_000.0 / (side * side) as f64; (side * side) as usize];
        let out = chi2_test(&obs, &exp, 5.0);
        assert!(out.p_value > 0.001, "{out:?}");
        let out1 = chi2_test(&obs1, &exp, 5.0);
        assert!(out1.p_value > 0.001, "{out1:?}");
    }

    #[test]
    fn padded_dimensions_are_decorrelated() {
        // Pairs drawn from two different dimensions of the same pixel must
        // fill the square uniformly (identical scrambles would put them on a
        // line or a lattice).
        let s = Sampler::new(9, 4, 77);
        let side = 16u32;
        let n = 16_384u32;
        let mut obs = vec![0.0f64; (side * side) as usize];
        let mut obs_xx = vec![0.0f64; (side * side) as usize];
        for i in 0..n {
            let (a, b) = (s.get_2d(i, 0), s.get_2d(i, 1));
            obs[cell(Vec2::new(a.x, b.y), side, side) as usize] += 1.0;
            obs_xx[cell(Vec2::new(a.x, b.x), side, side) as usize] += 1.0;
        }
        let exp = vec![n as f64 / (side * side) as f64; (side * side) as usize];
        for o in [&obs, &obs_xx] {
            let out = chi2_test(o, &exp, 5.0);
            assert!(out.p_value > 0.001, "{out:?}");
        }
    }

    #[test]
    fn many_points_at_once_are_the_points_one_by_one() {
        let mut rng = Rng::new(5, 9);
        for _ in 0..200 {
            let dim = Sampler::new(rng.next_u32(), rng.next_u32(), rng.next_u32())
                .dimension_2d(rng.next_u32() % 8);
            // any start (the last chunk short, indices wrapping past u32::MAX)
            let first = rng.next_u32();
            let n = 1 + (rng.next_u32() % 70) as usize;
            let mut many = vec![Vec2::ZERO; n];
            dim.get_many(first, &mut many);
            for (k, p) in many.iter().enumerate() {
                let one = dim.get(first.wrapping_add(k as u32));
                assert_eq!(
                    p.to_array().map(f32::to_bits),
                    one.to_array().map(f32::to_bits)
                );
            }
        }
    }

    #[test]
    fn deterministic_and_keyed_by_every_input() {
        let a = Sampler::new(1, 2, 3);
        let b = Sampler::new(1, 2, 3);
        for i in [0u32, 1, 17, 1 << 20, u32::MAX] {
            for d in 0..4 {
                assert_eq!(a.get_2d(i, d), b.get_2d(i, d));
                assert_eq!(a.get_1d(i, d), b.get_1d(i, d));
            }
        }
        let base = a.get_2d(5, 0);
        for other in [
            Sampler::new(2, 2, 3),
            Sampler::new(1, 3, 3),
            Sampler::new(1, 2, 4),
        ] {
            assert_ne!(other.get_2d(5, 0), base);
        }
        assert_ne!(a.get_2d(5, 1), base);
    }

    #[test]
    fn qmc_converges_faster_than_random() {
        // Smooth integrand with a known integral: (e - 1) * 2 / pi.
        let f = |p: Vec2| (p.x as f64).exp() * (std::f64::consts::PI * p.y as f64).sin();
        let exact = (std::f64::consts::E - 1.0) * 2.0 / std::f64::consts::PI;
        let (n, trials) = (256u32, 64u32);
        let (mut se_qmc, mut se_rng) = (0.0f64, 0.0f64);
        for t in 0..trials {
            let s = Sampler::new(3, 0, t);
            let mut rng = Rng::new(t as u64, 99);
            let q: f64 = (0..n).map(|i| f(s.get_2d(i, 0))).sum::<f64>() / n as f64;
            let r: f64 = (0..n).map(|_| f(rng.next_vec2())).sum::<f64>() / n as f64;
            se_qmc += (q - exact).powi(2);
            se_rng += (r - exact).powi(2);
        }
        let ratio = (se_qmc / se_rng).sqrt();
        // Owen-scrambled nets reach ~N^-1.5 on smooth integrands, so the
        // ratio is ~0.02 here; 0.2 leaves a wide margin.
        assert!(ratio < 0.2, "rmse ratio {ratio}");
    }

    #[test]
    fn rng_is_deterministic_uniform_and_streamed() {
        let mut a = Rng::new(42, 7);
        let mut b = Rng::new(42, 7);
        let mut c = Rng::new(42, 8);
        let xs: Vec<u32> = (0..100).map(|_| a.next_u32()).collect();
        let ys: Vec<u32> = (0..100).map(|_| b.next_u32()).collect();
        let zs: Vec<u32> = (0..100).map(|_| c.next_u32()).collect();
        assert_eq!(xs, ys);
        assert_ne!(xs, zs);
        let bins = 64;
        let mut obs = vec![0.0f64; bins];
        let n = 100_000;
        for _ in 0..n {
            let x = a.next_f32();
            assert!((0.0..1.0).contains(&x));
            obs[(x * bins as f32) as usize] += 1.0;
        }
        let out = chi2_test(&obs, &vec![n as f64 / bins as f64; bins], 5.0);
        assert!(out.p_value > 0.001, "{out:?}");
    }

    proptest! {
        #[test]
        fn values_are_in_unit_interval(seed: u32, frame: u32, pixel: u32, i: u32, d: u32) {
            let s = Sampler::new(seed, frame, pixel);
            let p = s.get_2d(i, d);
            let x = s.get_1d(i, d);
            prop_assert!((0.0..1.0).contains(&p.x) && (0.0..1.0).contains(&p.y));
            prop_assert!((0.0..1.0).contains(&x));
            prop_assert_eq!(p, Sampler::new(seed, frame, pixel).get_2d(i, d));
        }
    }
}
