//! Adam in one pass over each parameter: the arithmetic of candle's `AdamW` (which the
//! tests compare against, bit for bit), without its dozen temporary tensors per
//! parameter and step. The moments live in plain vectors; each parameter is written back
//! once. Parameters not on the CPU in f32 (the `cuda` feature) use candle's optimiser.

use candle_core::{CpuStorage, Storage, Tensor, Var};
use candle_nn::optim::{AdamW, Optimizer, ParamsAdamW};

/// One parameter and its two moments.
struct Slot {
    var: Var,
    m: Vec<f32>,
    v: Vec<f32>,
}

/// Adam with candle's `ParamsAdamW` (lr, betas, eps, decoupled weight decay).
pub struct Adam(Inner);

enum Inner {
    /// The fused CPU path.
    Fused {
        /// Parameters.
        slots: Vec<Slot>,
        /// Steps taken.
        step_t: usize,
        /// Hyper-parameters.
        params: ParamsAdamW,
    },
    /// candle's own, for parameters elsewhere.
    Candle(AdamW),
}

fn is_cpu_f32(v: &Var) -> bool {
    let (storage, layout) = v.storage_and_layout();
    matches!(&*storage, Storage::Cpu(CpuStorage::F32(_))) && layout.is_contiguous()
}

/// Reads a contiguous CPU f32 tensor's values.
fn with_values<T>(t: &Tensor, f: impl FnOnce(&[f32]) -> T) -> candle_core::Result<T> {
    let (storage, layout) = t.storage_and_layout();
    let Storage::Cpu(CpuStorage::F32(v)) = &*storage else {
        candle_core::bail!("adam: expected a CPU f32 tensor, got {:?}", t.dtype());
    };
    match layout.contiguous_offsets() {
        Some((a, b)) => Ok(f(&v[a..b])),
        None => candle_core::bail!("adam: tensor is not contiguous"),
    }
}

/// One step's constants, as candle computes them: in f64, then cast to f32 where its
/// tensor-by-scalar ops (`affine(mul, add)`: `v * mul + add` in f32) use them.
#[derive(Debug, Clone, Copy)]
struct StepConsts {
    b1: f32,
    omb1: f32,
    b2: f32,
    omb2: f32,
    sm: f32,
    sv: f32,
    decay: f32,
    eps: f32,
    lr: f32,
}

impl StepConsts {
    /// The constants of step `t` (from 1).
    fn new(params: &ParamsAdamW, t: usize) -> Self {
        let (lr, beta1, beta2) = (params.lr, params.beta1, params.beta2);
        let lr_lambda = lr * params.weight_decay;
        let scale_m = 1f64 / (1f64 - beta1.powi(t as i32));
        let scale_v = 1f64 / (1f64 - beta2.powi(t as i32));
        let f = |x: f64| x as f32;
        Self {
            b1: f(beta1),
            omb1: f(1.0 - beta1),
            b2: f(beta2),
            omb2: f(1.0 - beta2),
            sm: f(scale_m),
            sv: f(scale_v),
            decay: f(1f64 - lr_lambda),
            eps: f(params.eps),
            lr: f(lr),
        }
    }

    /// One parameter's update in place, with its gradient and moments.
    fn update(&self, theta: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]) {
        assert!(theta.len() == g.len() && g.len() == m.len() && m.len() == v.len());
        let c = *self;
        for (((t, &g), m), v) in theta.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            // candle: next_m = m * beta1 + g * (1 - beta1), and so on; every
            // `+ 0.0` is an `affine(mul, 0)` of candle's (it turns -0 into +0).
            let next_m = (*m * c.b1 + 0.0) + (g * c.omb1 + 0.0);
            let next_v = (*v * c.b2 + 0.0) + ((g * g) * c.omb2 + 0.0);
            let m_hat = next_m * c.sm + 0.0;
            let v_hat = next_v * c.sv + 0.0;
            let theta = *t * c.decay + 0.0;
            let adjusted = m_hat / (v_hat.sqrt() * 1.0 + c.eps);
            *t = theta - (adjusted * c.lr + 0.0);
            *m = next_m;
            *v = next_v;
        }
    }
}

/// The same Adam over parameters held as plain vectors (the fused training step's).
#[derive(Debug)]
pub(crate) struct SliceAdam {
    params: ParamsAdamW,
    step_t: usize,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
}

impl SliceAdam {
    /// Zero moments for parameters of these lengths.
    pub(crate) fn new(lens: impl IntoIterator<Item = usize>, params: ParamsAdamW) -> Self {
        let (m, v) = lens
            .into_iter()
            .map(|n| (vec![0.0; n], vec![0.0; n]))
            .unzip();
        Self {
            params,
            step_t: 0,
            m,
            v,
        }
    }

    /// One step: every parameter moved by its gradient.
    pub(crate) fn step(&mut self, theta: &mut [Vec<f32>], grads: &[Vec<f32>]) {
        assert!(theta.len() == self.m.len() && grads.len() == self.m.len());
        self.step_t += 1;
        let c = StepConsts::new(&self.params, self.step_t);
        for (((t, g), m), v) in theta
            .iter_mut()
            .zip(grads)
            .zip(self.m.iter_mut())
            .zip(self.v.iter_mut())
        {
            c.update(t, g, m, v);
        }
    }
}

impl Optimizer for Adam {
    type Config = ParamsAdamW;

    fn new(vars: Vec<Var>, params: ParamsAdamW) -> candle_core::Result<Self> {
        let vars: Vec<Var> = vars.into_iter().filter(|v| v.dtype().is_float()).collect();
        if !vars.iter().all(is_cpu_f32) {
            return Ok(Adam(Inner::Candle(AdamW::new(vars, params)?)));
        }
        let slots = vars
            .into_iter()
            .map(|var| {
                let n = var.elem_count();
                Slot {
                    var,
                    m: vec![0.0; n],
                    v: vec![0.0; n],
                }
            })
            .collect();
        Ok(Adam(Inner::Fused {
            slots,
            step_t: 0,
            params,
        }))
    }

    fn step(&mut self, grads: &candle_core::backprop::GradStore) -> candle_core::Result<()> {
        let (slots, step_t, params) = match &mut self.0 {
            Inner::Candle(opt) => return opt.step(grads),
            Inner::Fused {
                slots,
                step_t,
                params,
            } => (slots, step_t, params),
        };
        *step_t += 1;
        let c = StepConsts::new(params, *step_t);
        for slot in slots.iter_mut() {
            let Some(g) = grads.get(&slot.var) else {
                continue;
            };
            let g = g.contiguous()?;
            let next = with_values(&g, |g| {
                with_values(slot.var.as_tensor(), |theta| {
                    let mut out = theta.to_vec();
                    c.update(&mut out, g, &mut slot.m, &mut slot.v);
                    out
                })
            })??;
            slot.var.set(&Tensor::from_vec(
                next,
                slot.var.shape(),
                slot.var.device(),
            )?)?;
        }
        Ok(())
    }

    fn learning_rate(&self) -> f64 {
        match &self.0 {
            Inner::Fused { params, .. } => params.lr,
            Inner::Candle(opt) => opt.learning_rate(),
        }
    }

    fn set_learning_rate(&mut self, lr: f64) {
        match &mut self.0 {
            Inner::Fused { params, .. } => params.lr = lr,
            Inner::Candle(opt) => opt.set_learning_rate(lr),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    /// Three steps on random parameters and gradients (with zeros, negative zeros and
    /// large values among them), with and without weight decay: every parameter equal to
    /// candle's AdamW to the last bit.
    #[test]
    fn matches_candles_adamw_bit_for_bit() {
        let dev = Device::Cpu;
        for weight_decay in [0.0, 0.01] {
            let params = ParamsAdamW {
                lr: 1e-3,
                weight_decay,
                ..ParamsAdamW::default()
            };
            let init = |seed: u64, n: usize| {
                let mut s = seed;
                (0..n)
                    .map(|i| {
                        s = s
                            .wrapping_mul(6364136223846793005)
                            .wrapping_add(1442695040888963407);
                        match i % 17 {
                            0 => 0.0,
                            1 => -0.0,
                            2 => 300.0,
                            _ => ((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5,
                        }
                    })
                    .collect::<Vec<f32>>()
            };
            let make = || {
                vec![
                    Var::from_vec(init(1, 60), (6, 10), &dev).unwrap(),
                    Var::from_vec(init(2, 7), 7, &dev).unwrap(),
                ]
            };
            let (a, b) = (make(), make());
            let mut ours = Adam::new(a.clone(), params.clone()).unwrap();
            assert!(matches!(ours.0, Inner::Fused { .. }));
            let mut theirs = AdamW::new(b.clone(), params.clone()).unwrap();
            for step in 0..3u64 {
                let loss = |vars: &[Var]| {
                    let mut total = Tensor::zeros((), DType::F32, &dev).unwrap();
                    for (k, v) in vars.iter().enumerate() {
                        let c = Tensor::from_vec(
                            init(10 + step * 3 + k as u64, v.elem_count()),
                            v.shape(),
                            &dev,
                        )
                        .unwrap();
                        let term = (v.as_tensor() * &c).unwrap().sqr().unwrap();
                        total = (total + term.sum_all().unwrap()).unwrap();
                    }
                    total
                };
                ours.backward_step(&loss(&a)).unwrap();
                theirs.backward_step(&loss(&b)).unwrap();
                for (x, y) in a.iter().zip(&b) {
                    let xs = x.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                    let ys = y.flatten_all().unwrap().to_vec1::<f32>().unwrap();
                    let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&xs), bits(&ys), "step {step}, decay {weight_decay}");
                }
            }
        }
    }
}
