//! Steady-state SAC updates and batch sampling allocate nothing (a counting global allocator).
//!
//! Except for what the matrix-product crate under coadapt-nn allocates on every product, told
//! apart by alignment and not counted: packing buffers (aligned to 16–128 bytes, in both
//! `matrixmultiply` and `gemm`) and `gemm` 0.19's `vec![false; mc / MR]` (alignment 1). Every
//! buffer this crate could allocate in an update (`Vec<f32>`, `Vec<u32>`, `Matrix`, `Grads`) is
//! aligned to 4 or 8 bytes, so it counts.
//!
//! The updates run inside a rayon pool, as the training loop runs them: a `join` called from a
//! thread outside the pool goes through rayon's global injector queue, which allocates a block
//! every 63 jobs.

use coadapt_params::Check;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use coadapt_sac::{Batch, Dims, ReplayBuffers, ReplayParams, Sac, SacParams, Transition};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Counts every allocation and reallocation that could be ours (see the module doc).
struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(layout);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(Layout::from_size_align(new_size, layout.align()).unwrap());
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

fn count(layout: Layout) {
    if (2..=8).contains(&layout.align()) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn updates_and_sampling_do_not_allocate_in_steady_state() {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    pool.install(train_and_count);
}

fn train_and_count() {
    let dims = Dims { robot_obs: 17, design: 6, action: 6 };
    let mut buffers = ReplayBuffers::new(dims, &ReplayParams::default().check().unwrap());
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    buffers.start_design(&[1.0; 6]).unwrap();
    for _ in 0..500 {
        let mut obs = [1.0f32; 23];
        obs[..17].iter_mut().for_each(|v| *v = rng.random());
        let action: [f32; 6] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        buffers.push(&Transition { obs: &obs, action: &action, reward: 1.0, next_obs: &obs, terminal: false }).unwrap();
    }
    let params = SacParams { q_hidden: vec![64; 3], policy_hidden: vec![64; 3], ..Default::default() };
    let mut sac = Sac::new(&params.check().unwrap(), 23, 6, &mut rng);
    let mut batch = Batch::default();
    let mut step = |rng: &mut ChaCha8Rng| {
        buffers.individual_batch(rng, &mut batch).unwrap();
        sac.update(&batch, rng);
        buffers.population_batch(rng, &mut batch).unwrap();
        sac.update(&batch, rng);
    };
    (0..3).for_each(|_| step(&mut rng));
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    (0..20).for_each(|_| step(&mut rng));
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed) - before, 0, "allocations during 40 steady-state updates");
}
