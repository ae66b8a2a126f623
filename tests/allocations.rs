//! The sample loop allocates nothing (issue 13, "no per-sample
//! allocation"): a `mis` frame makes as many heap allocations at 64 spp as
//! at 4, its per-pixel and per-batch buffers living on the stack. Counted
//! by a global allocator, so this binary holds one test: another running
//! beside it would add its own allocations to the count.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use common::*;
use fresco::render::{Mode, RenderParams, Renderer};
use fresco::scene::Scene;

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        System.alloc(layout)
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

/// Heap allocations of the second `mis` frame of helico at `spp` (the
/// first warms the thread pool and the scene's caches), and its samples.
fn second_frame_allocations(scene: &Scene, spp: u32) -> (u64, u64) {
    let (width, height) = (128, 72);
    let params = RenderParams {
        mode: Mode::Mis,
        width,
        height,
        sampling: fresco::sampling::SamplingSettings {
            spp,
            seed: 1,
            ..Default::default()
        },
        ..RenderParams::default()
    };
    let mut renderer = Renderer::new(scene, params).unwrap();
    renderer.render(1).unwrap();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    renderer.render(2).unwrap();
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    (after - before, (width * height) as u64 * spp as u64)
}

#[test]
fn a_mis_frame_allocates_the_same_at_any_sample_count() {
    let scene = Scene::load(shot("helico.usda")).unwrap();
    let (few, _) = second_frame_allocations(&scene, 4);
    let (many, samples) = second_frame_allocations(&scene, 64);
    // a per-frame count (images, tiles, stats); the thread pool's own
    // bookkeeping may add a few, never one per batch of samples (a batch
    // is 64 samples: 9216 allocations at 64 spp)
    let slack = samples / 10_000;
    assert!(
        many <= few + slack,
        "{many} allocations at 64 spp against {few} at 4 ({samples} samples)"
    );
}
