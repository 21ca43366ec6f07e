//! The sampled-data loop does not allocate per sample: the number of allocations of a run
//! does not grow with its length (the trace is pre-sized here, so pushes do not reallocate).
//! Only the allocations of the thread that runs the simulation are counted (the test harness's
//! own threads allocate at moments that depend on the machine's load).

// A counting wrapper around the system allocator needs `unsafe impl GlobalAlloc`.
#![allow(unsafe_code)]

use gearforge_core::sim::{
    Coef, LinearStateFeedback, Noise, NormalFormPlant, SimConfig, Simulation, Sine,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Const-initialised and without a destructor: using it inside the allocator cannot
    // allocate or recurse.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_for(duration: f64) -> usize {
    let plant = NormalFormPlant::new(
        vec![
            Coef::Const(-1.0),
            Coef::func(|t| -2.0 - 0.1 * t.sin()),
            Coef::Const(-3.0),
            Coef::Const(-1.0),
        ],
        Coef::Const(1.0),
    )
    .expect("plant");
    let mut ctrl = LinearStateFeedback::new(vec![1.0, 4.0, 6.0, 4.0], 1.0).expect("controller");
    let mut d = Noise::new(1, 0.1).expect("noise");
    let mut n = Noise::new(2, 0.001).expect("noise");
    let reference = Sine {
        amplitude: 1.0,
        frequency: 0.1,
    };
    let cfg = SimConfig {
        duration,
        sample_time: 1e-3,
        step: 2.5e-4,
        record_every: 7,
        settle_time: 0.0,
    };
    let before = allocations();
    let trace = Simulation::new(&plant, &reference, &cfg)
        .initial_state(&[0.2, 0.0, 0.0, 0.0])
        .disturbance(&mut d)
        .measurement(&mut n)
        .run(&mut ctrl)
        .expect("run");
    let count = allocations() - before;
    assert!(trace.diverged_at.is_none());
    count
}

#[test]
fn allocations_do_not_grow_with_the_number_of_samples() {
    let short = allocations_for(1.0);
    let long = allocations_for(100.0);
    assert_eq!(
        short, long,
        "a 100x longer run allocated {long} times instead of {short}"
    );
    assert!(short < 20, "{short} allocations");
}
