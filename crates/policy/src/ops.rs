//! candle custom ops around [`crate::kernels`]: a fused NHWC convolution + bias + ELU with
//! its backward pass, so candle's autograd drives the fast kernels.

use candle_core::backend::BackendStorage;
use candle_core::{CpuStorage, CustomOp2, CustomOp3, Layout, Shape, Tensor};

use crate::kernels::{
    ConvShape, conv_backward_flat, conv_forward, elu_backward, flat_backward_len,
};

fn slice<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> candle_core::Result<&'a [f32]> {
    let CpuStorage::F32(v) = s else {
        candle_core::bail!("{what}: expected f32, got {:?}", s.dtype());
    };
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => candle_core::bail!("{what}: tensor is not contiguous"),
    }
}

fn shape_of(x: &Layout, w: &Layout, stride: usize) -> candle_core::Result<ConvShape> {
    let (xd, wd) = (x.dims(), w.dims());
    if xd.len() != 4 || wd.len() != 4 || xd[3] != wd[3] {
        candle_core::bail!(
            "conv: input {xd:?} (NHWC) and weights {wd:?} (K, kh, kw, C) do not fit"
        );
    }
    if xd[1] < wd[1] || xd[2] < wd[2] {
        candle_core::bail!("conv: input {xd:?} is smaller than the kernel {wd:?}");
    }
    Ok(ConvShape {
        n: xd[0],
        h: xd[1],
        w: xd[2],
        c: xd[3],
        k: wd[0],
        kh: wd[1],
        kw: wd[2],
        stride,
    })
}

/// `elu(conv(x, w) + b)`, NHWC, valid padding; `elu: false` leaves out the activation.
#[derive(Debug, Clone, Copy)]
pub struct ConvElu {
    /// Stride.
    pub stride: usize,
    /// Apply ELU.
    pub elu: bool,
    /// Compute the input gradient in backward (false for the first layer).
    pub need_dx: bool,
}

impl CustomOp3 for ConvElu {
    fn name(&self) -> &'static str {
        "conv-elu-nhwc"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let s = shape_of(l1, l2, self.stride)?;
        let (x, w, b) = (
            slice(s1, l1, "conv input")?,
            slice(s2, l2, "conv weights")?,
            slice(s3, l3, "conv bias")?,
        );
        if b.len() != s.k {
            candle_core::bail!("conv: bias has {} values for {} channels", b.len(), s.k);
        }
        let y = conv_forward(x, w, b, &s, self.elu);
        Ok((
            CpuStorage::F32(y),
            Shape::from_dims(&[s.n, s.oh(), s.ow(), s.k]),
        ))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let dpre = if self.elu {
            res.apply_op2_no_bwd(&grad, &EluGrad)?
        } else {
            grad
        };
        let flat = x.apply_op3_no_bwd(
            w,
            &dpre,
            &ConvBackward {
                stride: self.stride,
                need_dx: self.need_dx,
            },
        )?;
        let (nx, nw) = (
            if self.need_dx { x.elem_count() } else { 0 },
            w.elem_count(),
        );
        let k = w.dims()[0];
        let dx = if self.need_dx {
            Some(flat.narrow(0, 0, nx)?.reshape(x.shape())?)
        } else {
            None
        };
        let dw = flat.narrow(0, nx, nw)?.reshape(w.shape())?;
        let db = flat.narrow(0, nx + nw, k)?;
        Ok((dx, Some(dw), Some(db)))
    }
}

/// Gradient through ELU from its output.
struct EluGrad;

impl CustomOp2 for EluGrad {
    fn name(&self) -> &'static str {
        "elu-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (y, g) = (slice(s1, l1, "elu output")?, slice(s2, l2, "elu grad")?);
        if y.len() != g.len() {
            candle_core::bail!("elu grad: {} outputs, {} gradients", y.len(), g.len());
        }
        Ok((CpuStorage::F32(elu_backward(y, g)), l1.shape().clone()))
    }
}

/// `[dx | dw | db]` flattened (dx empty unless requested).
struct ConvBackward {
    stride: usize,
    need_dx: bool,
}

impl CustomOp3 for ConvBackward {
    fn name(&self) -> &'static str {
        "conv-nhwc-backward"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let s = shape_of(l1, l2, self.stride)?;
        let (x, w, dy) = (
            slice(s1, l1, "conv input")?,
            slice(s2, l2, "conv weights")?,
            slice(s3, l3, "conv grad")?,
        );
        if dy.len() != s.y_len() {
            candle_core::bail!(
                "conv backward: gradient has {} values, output has {}",
                dy.len(),
                s.y_len()
            );
        }
        let mut flat = vec![0.0f32; flat_backward_len(&s, self.need_dx)];
        conv_backward_flat(x, w, dy, &s, self.need_dx, &mut flat);
        let n = flat.len();
        Ok((CpuStorage::F32(flat), Shape::from_dims(&[n])))
    }
}
