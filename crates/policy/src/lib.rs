//! The lanekeep learner: images and labels in, steering out. Knows nothing of cars.
//!
//! - [`model`]: the thesis's PilotNet variant (layer shapes and the 484,091-parameter
//!   count in its docs), NHWC, seeded initialisation and dropout.
//! - [`kernels`] and [`ops`]: the CPU convolution as im2col + one gemm with bias and ELU
//!   fused, its weight and input gradients as gemms (no input gradient for the first
//!   layer), wired into candle's autograd as custom ops. On other devices (the `cuda`
//!   feature) the model uses candle's stock convolution instead.
//! - [`direct`]: the forward product of the layers with many output positions per
//!   filter without im2col (AVX2 and FMA), bit for bit gemm's.
//! - `elu` (private): the activation and its gradient; an AVX2 loop bit for bit the
//!   scalar one.
//! - [`wgrad`]: the convolutions' weight gradients without im2col (AVX2 and FMA), bit
//!   for bit gemm's.
//! - [`dgrad`]: the convolutions' input gradients without the `dcols` matrix (AVX2 and
//!   FMA), bit for bit gemm's and col2im's.
//! - `infer` (private): [`PilotNet::predict`] on the CPU, frame by frame in buffers kept
//!   per thread, candle's forward pass to the bit.
//! - [`adam`]: Adam in one pass per parameter, candle's AdamW arithmetic to the bit.
//! - [`step`]: the CPU training step (forward, loss, backward, L2, EWC, Adam) in buffers
//!   kept across steps; candle's autograd is its reference and trains on other devices.
//! - [`train`](mod@train): Adam (lr 1e-4), batch 50, MSE, L2 1e-4, dropout keep 0.8,
//!   seeded split, shuffling and masks, validation MSE per epoch.
//! - [`ewc`]: EWC with per-task anchors and online EWC; output and empirical Fishers.
//! - [`rehearsal`]: reservoir (Vitter's algorithm R) and FIFO buffers.
//! - [`checkpoint`]: safetensors weights plus JSON metadata, EWC anchors included.
//! - [`numerics`]: what decides the kernels' bits on this machine (vector extensions,
//!   the L1 data cache gemm's block lengths come from), for golden files' platform keys.
//! - [`roofline`]: one image's training and inference arithmetic and this CPU's FMA
//!   peak, which bound their throughput (`lanekeep bench policy`, `bench loop`).

pub mod adam;
pub mod checkpoint;
pub mod dgrad;
pub mod direct;
mod direct512;
mod elu;
pub mod error;
pub mod ewc;
mod infer;
pub mod kernels;
pub mod model;
pub mod numerics;
pub mod ops;
pub mod rehearsal;
pub mod roofline;
mod scratch;
pub mod step;
pub mod train;
pub mod wgrad;
mod wgrad512;

pub use checkpoint::{Checkpoint, checkpoint_from_bytes, load_checkpoint, save_checkpoint};
pub use error::{PolicyError, Result};
pub use ewc::{
    Anchor, DEFAULT_FISHER_SAMPLES, DEFAULT_LAMBDA, Ewc, EwcMode, FisherKind, ParamMap,
    diagonal_fisher,
};
pub use model::{
    Architecture, Dropout, FRAME_BYTES, INPUT_H, INPUT_W, PilotNet, check_input_size,
    images_to_tensor,
};
pub use rehearsal::{DEFAULT_CAPACITY, Fifo, Reservoir};
pub use train::{
    CallersPool, EpochPool, Examples, TrainConfig, TrainReport, evaluate_mse, train, train_split,
    train_split_in,
};
