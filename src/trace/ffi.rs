//! Ray/hit layouts matching the Embree library we actually link.
//!
//! `embree4-sys = 0.0.10` runs bindgen over the Embree **4.2** headers, but the
//! library shipped in the `embreex` wheel is Embree **4.4**, built with
//! `RTC_GEOMETRY_INSTANCE_ARRAY`. That build appends an `instPrimID[1]` field to
//! `RTCHit` (and an `instPrimID[1][K]` block to `RTCHitK`), and Embree writes it
//! on every hit. The 4.2 structs are therefore too small: `RTCRayHit` is 80
//! bytes in the bindings but 96 bytes in the library, and a call through the
//! 4.2 layout scribbles 4 bytes past the end of the caller's struct. We use the
//! layouts below instead (they are a superset: a library without instance
//! arrays simply never touches the extra field). `tests::abi_*` check the sizes
//! and that Embree writes nothing past them.
//!
//! The argument structs (`RTCIntersectArguments`, `RTCOccludedArguments`) are
//! only ever passed as null pointers (Embree then uses its defaults), and the
//! ray query context likewise, so their (also grown) layouts never matter.
//!
//! The error callback is declared with a plain `u32` code: the bindings type it
//! as a Rust enum, and a code the 4.2 headers do not know would be undefined
//! behaviour to receive as that enum.

use embree4_sys::{RTCRay, RTCRay16};

pub(crate) const INVALID_ID: u32 = u32::MAX;

/// `RTCHit` of Embree 4.4 with `RTC_GEOMETRY_INSTANCE_ARRAY` (36 bytes, padded to 48).
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug)]
pub(crate) struct Hit1 {
    pub ng_x: f32,
    pub ng_y: f32,
    pub ng_z: f32,
    pub u: f32,
    pub v: f32,
    pub prim_id: u32,
    pub geom_id: u32,
    pub inst_id: [u32; 1],
    pub inst_prim_id: [u32; 1],
}

/// `RTCRayHit` of Embree 4.4 (96 bytes; the 4.2 bindings say 80).
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug)]
pub(crate) struct RayHit1 {
    pub ray: RTCRay,
    pub hit: Hit1,
}

/// `RTCHitK` of Embree 4.4 for packet width `K`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub(crate) struct HitK<const K: usize> {
    pub ng_x: [f32; K],
    pub ng_y: [f32; K],
    pub ng_z: [f32; K],
    pub u: [f32; K],
    pub v: [f32; K],
    pub prim_id: [u32; K],
    pub geom_id: [u32; K],
    pub inst_id: [[u32; K]; 1],
    pub inst_prim_id: [[u32; K]; 1],
}

/// `RTCRayHit16` (64-byte aligned).
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub(crate) struct RayHit16 {
    pub ray: RTCRay16,
    pub hit: HitK<16>,
}

/// Valid mask for a packet, with the packet's alignment.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub(crate) struct Valid16(pub [i32; 16]);

/// The error callback with an integer error code (see module docs).
pub(crate) type ErrorCallback =
    unsafe extern "C" fn(user: *mut std::ffi::c_void, code: u32, msg: *const std::ffi::c_char);

const _: () = {
    assert!(std::mem::size_of::<RayHit1>() == 96);
    assert!(std::mem::align_of::<RayHit1>() == 16);
    assert!(std::mem::offset_of!(RayHit1, hit) == 48);
    assert!(std::mem::size_of::<HitK<16>>() == 9 * 64);
    assert!(std::mem::offset_of!(RayHit16, hit) == 12 * 64);
    assert!(std::mem::size_of::<RayHit16>() == 21 * 64);
    assert!(std::mem::size_of::<RTCRay>() == 48);
};
