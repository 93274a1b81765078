//! The online HMM decoder runs inside the 50 Hz control loop: a step must not allocate.
//! A counting global allocator (this test binary only) checks it on a real generated stream.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use hir::online::{DecoderOptions, OnlineDecoder};
use operator_model::generator::{generate, true_model, GeneratorOptions};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn online_step_does_not_allocate() {
    let options = GeneratorOptions {
        n_sequences: 1,
        samples_per_sequence: 2000,
        ..Default::default()
    };
    let stream = generate(&options, 4).unwrap().remove(0).forces_n;
    let model = true_model(&options).unwrap();
    let mut decoder = OnlineDecoder::new(&model, DecoderOptions::default()).unwrap();
    let before = allocations();
    let mut changes = 0u32;
    for x in &stream {
        let step = decoder.step(x[0], x[1]);
        changes += u32::from(step.change.is_some());
    }
    decoder.reset();
    decoder.step(40.0, 0.0);
    decoder.step(f64::NAN, 1.0);
    let during = allocations() - before;
    assert_eq!(
        during,
        0,
        "{during} allocations in {} steps",
        stream.len() + 2
    );
    assert!(
        changes > 5,
        "the stream exercised the change detector ({changes} changes)"
    );
    // The counter works: a Vec allocates.
    let v = vec![1u8; 16];
    assert!(allocations() > before, "{v:?}");
}

/// With online adaptation on, a step still does not allocate: emission and transition updates,
/// the reference filter, rollback checks and a rollback all work in the buffers allocated when
/// the decoder was built.
#[test]
fn online_step_with_adaptation_does_not_allocate() {
    use operator_model::generator::{generate_human, HumanOptions};
    let options = HumanOptions {
        n_sequences: 2,
        samples_per_sequence: 3000,
        ..Default::default()
    };
    let streams = generate_human(&options, 77).unwrap();
    let model = hir::GaussianHmm::shipped().unwrap();
    let mut decoder = OnlineDecoder::new(
        &model,
        DecoderOptions {
            // Checks every 50 samples with no tolerance, so that rollbacks happen too.
            adaptation: Some(hir::AdaptOptions {
                check_samples: 50,
                rollback_nats_per_sample: 0.0,
                ..Default::default()
            }),
            ..Default::default()
        },
    )
    .unwrap();
    let before = allocations();
    for s in &streams {
        for x in &s.forces_n {
            decoder.step(x[0], x[1]);
        }
        decoder.reset();
    }
    let stats = decoder.adaptation_stats().unwrap();
    decoder.reset_adaptation();
    decoder.step(8.0, 1.0);
    let during = allocations() - before;
    assert_eq!(during, 0, "{during} allocations");
    // The run exercised every part of the adaptation.
    assert!(stats.emission_updates > 1000, "{stats:?}");
    assert!(stats.transition_updates > 10, "{stats:?}");
    assert!(stats.checks > 10 && stats.rollbacks > 0, "{stats:?}");
    assert_eq!(
        decoder.model(),
        &model,
        "reset_adaptation restores the trained model"
    );
}
