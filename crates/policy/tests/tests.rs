//! The policy crate's integration tests: the fused training step and the learner. One test
//! binary, since each links the whole stack.

mod fused_step;
mod policy;
