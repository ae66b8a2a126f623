//! The limits of one render command, checked before any work starts: a
//! request that cannot finish, or that the sampler cannot serve, is refused
//! naming its flag (exit 2) instead of running for days or exhausting memory.

use super::frames::{FrameList, MAX_FRAMES};

/// Largest `--spp`. Sample indices are 32-bit and the sampler's values carry
/// 24 bits, and environment pixels double their rays up to 16 x `--spp`:
/// past 2^24 / 16 samples a pixel's sample values start to repeat.
pub const MAX_SPP: u32 = 1 << 20;

/// Largest `--threads`: the pool starts every worker up front, and beyond a
/// thousand workers on any machine extra threads only cost their stacks.
pub const MAX_THREADS: usize = 1024;

/// Largest width x height x `--spp` of one frame: 2^36 camera samples (and up
/// to 16 times that for environment pixels) is hours of tracing a frame.
pub const MAX_SAMPLES_PER_FRAME: u64 = 1 << 36;

/// Everything a render command asks for that has a limit.
pub struct RenderRequest<'a> {
    pub width: usize,
    pub height: usize,
    pub spp: u32,
    pub threads: Option<usize>,
    pub warmup: i64,
    pub frames: &'a FrameList,
}

/// The first limit the request exceeds, as a message naming its flag.
pub fn check(r: &RenderRequest) -> Result<(), String> {
    if !(1..=MAX_SPP).contains(&r.spp) {
        return Err(format!("--spp {} must be in [1, {MAX_SPP}]", r.spp));
    }
    if let Some(t) = r.threads {
        if !(1..=MAX_THREADS).contains(&t) {
            return Err(format!("--threads {t} must be in [1, {MAX_THREADS}]"));
        }
    }
    let samples = (r.width as u64) * (r.height as u64) * u64::from(r.spp);
    if samples > MAX_SAMPLES_PER_FRAME {
        return Err(format!(
            "--res {}x{} with --spp {} is {samples} camera samples a frame, more than {MAX_SAMPLES_PER_FRAME}",
            r.width, r.height, r.spp
        ));
    }
    let warmup = u64::try_from(r.warmup)
        .map_err(|_| format!("--warmup {} must not be negative", r.warmup))?;
    if warmup.saturating_add(r.frames.listed()) > MAX_FRAMES {
        return Err(format!(
            "--warmup {} with {} listed frames is more than {MAX_FRAMES} frames, the limit of one command",
            r.warmup,
            r.frames.listed()
        ));
    }
    Ok(())
}
