//! Per-thread scratch for the convolution kernels (im2col's matrix, the direct input
//! gradient's rows), kept between calls.
//!
//! A buffer made per call, or per rayon split, was grown and zeroed again on every
//! training step: conv2's im2col matrix alone is 1.6 MB, fresh pages each time (page
//! faults, then a memset), a few times per layer and step. A pool thread now keeps one
//! buffer as large as the largest any call has needed. Its contents never carry between
//! uses: every kernel that takes it overwrites what it reads.

use std::cell::RefCell;

thread_local! {
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// Runs `f` with this thread's scratch buffer (any length; grow it as needed). Should
/// `f` be entered again on this thread while the buffer is lent (rayon can run another
/// task on a thread that waits), the inner call gets a fresh buffer.
pub(crate) fn with_scratch<T>(f: impl FnOnce(&mut Vec<f32>) -> T) -> T {
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buf) => f(&mut buf),
        Err(_) => f(&mut Vec::new()),
    })
}

#[cfg(test)]
mod tests {
    use super::with_scratch;

    #[test]
    fn the_buffer_is_kept_between_calls_and_a_nested_call_gets_its_own() {
        with_scratch(|b| {
            b.clear();
            b.resize(1000, 1.0);
        });
        let kept = with_scratch(|b| {
            let nested = with_scratch(|inner| {
                assert!(inner.is_empty());
                inner.push(2.0);
                inner.len()
            });
            assert_eq!(nested, 1);
            (b.len(), b.capacity())
        });
        assert_eq!(kept.0, 1000);
        assert!(kept.1 >= 1000);
    }
}
