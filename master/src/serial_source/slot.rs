//! A wait-free single-producer single-consumer "newest value" slot (a triple buffer).
//!
//! The writer always owns one of three cells, the reader owns another and the third is the
//! "back" cell, named by an atomic byte together with a NEW flag. Publishing writes the writer's
//! cell and swaps it with the back cell; reading swaps the back cell in only if it is NEW. Each
//! side does one atomic swap and never waits for the other, so the 50 Hz loop can read the
//! newest sample without ever blocking on the serial reader thread.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;

const INDEX_MASK: u8 = 0b011;
const NEW: u8 = 0b100;

struct Cells<T> {
    cells: [UnsafeCell<T>; 3],
    back: AtomicU8,
}

// SAFETY: at any time each cell index is owned by exactly one of writer, back and reader (the
// swaps exchange ownership atomically with AcqRel ordering, which also publishes the written
// value), so no cell is accessed by two threads at once. `T: Send` is enough to move values.
unsafe impl<T: Send> Sync for Cells<T> {}

/// The producing half; see the module doc.
pub struct SlotWriter<T> {
    shared: Arc<Cells<T>>,
    index: u8,
}

/// The consuming half; see the module doc.
pub struct SlotReader<T> {
    shared: Arc<Cells<T>>,
    index: u8,
}

/// Creates a slot holding `initial` (what the reader sees before the first publish).
pub fn newest_slot<T: Copy + Send>(initial: T) -> (SlotWriter<T>, SlotReader<T>) {
    let shared = Arc::new(Cells {
        cells: [
            UnsafeCell::new(initial),
            UnsafeCell::new(initial),
            UnsafeCell::new(initial),
        ],
        back: AtomicU8::new(1),
    });
    (
        SlotWriter {
            shared: Arc::clone(&shared),
            index: 0,
        },
        SlotReader { shared, index: 2 },
    )
}

impl<T: Copy> SlotWriter<T> {
    /// Publishes `value` as the newest; never blocks, never allocates.
    pub fn publish(&mut self, value: T) {
        // SAFETY: `self.index` is owned by the writer (see the Sync impl).
        unsafe { *self.shared.cells[usize::from(self.index)].get() = value };
        let old = self.shared.back.swap(self.index | NEW, Ordering::AcqRel);
        self.index = old & INDEX_MASK;
    }
}

impl<T: Copy> SlotReader<T> {
    /// The newest published value (or the previous one again if nothing new arrived);
    /// never blocks, never allocates.
    pub fn latest(&mut self) -> T {
        if self.shared.back.load(Ordering::Relaxed) & NEW != 0 {
            let old = self.shared.back.swap(self.index, Ordering::AcqRel);
            self.index = old & INDEX_MASK;
        }
        // SAFETY: `self.index` is owned by the reader (see the Sync impl).
        unsafe { *self.shared.cells[usize::from(self.index)].get() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reader_sees_initial_then_newest() {
        let (mut w, mut r) = newest_slot(0u64);
        assert_eq!(r.latest(), 0);
        w.publish(1);
        w.publish(2);
        assert_eq!(r.latest(), 2);
        assert_eq!(r.latest(), 2);
        w.publish(3);
        assert_eq!(r.latest(), 3);
    }

    #[test]
    fn concurrent_reader_sees_monotonic_untorn_values() {
        // each value is (n, !n): a torn read would break the relation
        let (mut w, mut r) = newest_slot((0u64, !0u64));
        let writer = std::thread::spawn(move || {
            for n in 1..=200_000u64 {
                w.publish((n, !n));
            }
        });
        let mut last = 0;
        loop {
            let (n, check) = r.latest();
            assert_eq!(check, !n, "torn read");
            assert!(n >= last, "went backwards: {n} < {last}");
            last = n;
            if n == 200_000 {
                break;
            }
        }
        writer.join().unwrap();
    }
}
