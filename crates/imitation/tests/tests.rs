//! The imitation crate's integration tests: configs, datasets, the experiment runner, the
//! lockstep loop, recording and supervision. One test binary, since each links the whole
//! stack.

mod config;
mod dataset;
mod experiment;
mod lockstep;
mod record;
mod supervise;
