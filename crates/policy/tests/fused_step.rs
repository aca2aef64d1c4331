//! The fused CPU training step (step.rs) against candle's autograd, the reference: the
//! same loss and, per layer, the same gradients within float32 round-off, with dropout,
//! L2 and EWC anchors; and a whole training run through it against one through candle.

use std::collections::BTreeMap;

use candle_core::{Device, Tensor};
use candle_nn::optim::{Optimizer, ParamsAdamW};
use lanekeep_policy::adam::Adam;
use lanekeep_policy::model::ConvSpec;
use lanekeep_policy::step::FusedTrainer;
use lanekeep_policy::{Anchor, Architecture, Dropout, Ewc, EwcMode, FRAME_BYTES, PilotNet};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn frames(n: usize, seed: u64) -> Vec<u8> {
    let mut s = seed;
    (0..n * FRAME_BYTES)
        .map(|i| {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            // Smooth rows with noise, so activations fall on both sides of the ELU.
            ((i / 600 % 200) as u64 + (s >> 58)) as u8
        })
        .collect()
}

fn labels(n: usize) -> Vec<f32> {
    (0..n).map(|i| (i as f32 * 0.37).sin() * 0.4).collect()
}

/// Two EWC anchors with positive Fishers, away from the parameters.
fn ewc_for(net: &PilotNet, lambda: f64) -> Ewc {
    let mut ewc = Ewc::new(lambda, EwcMode::PerTask).unwrap();
    for k in 0..2u32 {
        let (mut fisher, mut params) = (BTreeMap::new(), BTreeMap::new());
        for (name, v) in net.params() {
            let t = v.as_tensor();
            let n = t.elem_count();
            let f: Vec<f32> = (0..n)
                .map(|i| (((i as u32).wrapping_mul(2_654_435_761) ^ k) % 1000) as f32 / 1e5)
                .collect();
            fisher.insert(
                name.clone(),
                Tensor::from_vec(f, t.dims(), t.device()).unwrap(),
            );
            // Detached: an anchor computed from a variable would carry its gradient.
            let shifted = (t + 0.01 * f64::from(k + 1)).unwrap().detach();
            params.insert(name.clone(), shifted);
        }
        ewc.anchors.push(Anchor { fisher, params });
    }
    ewc
}

/// candle's loss and gradients for the same batch, dropout stream, L2 and EWC.
fn reference(
    net: &PilotNet,
    f: &[u8],
    y: &[f32],
    keep: f64,
    seed: u64,
    l2: f64,
    ewc: Option<&Ewc>,
) -> (f32, Vec<Vec<f32>>) {
    let dev = net.device();
    let x = lanekeep_policy::images_to_tensor(f, dev).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pred = net
        .forward(
            &x,
            Some(Dropout {
                keep,
                rng: &mut rng,
            }),
        )
        .unwrap();
    let yt = Tensor::from_slice(y, y.len(), dev).unwrap();
    let mut loss = (pred - yt).unwrap().sqr().unwrap().mean_all().unwrap();
    for (name, v) in net.params() {
        if name.ends_with(".weight") {
            let term = (v.as_tensor().sqr().unwrap().sum_all().unwrap() * (0.5 * l2)).unwrap();
            loss = (loss + term).unwrap();
        }
    }
    if let Some(p) = ewc.and_then(|e| e.penalty(net).unwrap()) {
        loss = (loss + p).unwrap();
    }
    let grads = loss.backward().unwrap();
    let g = net
        .params()
        .iter()
        .map(|(_, v)| {
            grads
                .get(v.as_tensor())
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
        })
        .collect();
    (loss.to_scalar::<f32>().unwrap(), g)
}

/// Largest difference relative to the gradient's largest magnitude.
fn rel(a: &[f32], b: &[f32]) -> f32 {
    let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-12);
    a.iter()
        .zip(b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

fn tiny() -> Architecture {
    Architecture {
        name: "tiny".into(),
        convs: vec![
            ConvSpec {
                filters: 4,
                kernel: 6,
                stride: 6,
            },
            ConvSpec {
                filters: 6,
                kernel: 3,
                stride: 2,
            },
        ],
        hidden: vec![8, 5],
        normalisation: "x / 127.5 - 1".into(),
    }
}

fn check_gradients(arch: Architecture, n: usize, keep: f64, l2: f64, with_ewc: bool) {
    let dev = Device::Cpu;
    let net = PilotNet::new(arch, 7, &dev).unwrap();
    let ewc = with_ewc.then(|| ewc_for(&net, 5000.0));
    let (f, y) = (frames(n, 3), labels(n));
    let (want_loss, want) = reference(&net, &f, &y, keep, 11, l2, ewc.as_ref());
    let mut ft = FusedTrainer::new(&net, ParamsAdamW::default(), l2, ewc.as_ref())
        .unwrap()
        .expect("the CPU has the fused step");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let loss = ft.gradients_of(&f, &y, keep, &mut rng).unwrap();
    assert!(
        (loss.total - want_loss).abs() <= 1e-5 * want_loss.abs().max(1.0),
        "loss {} vs candle's {want_loss}",
        loss.total
    );
    assert_eq!(loss.penalty.is_some(), with_ewc);
    for ((name, _), (got, want)) in net.params().iter().zip(ft.gradients().iter().zip(&want)) {
        let r = rel(got, want);
        // Measured: at most 1.2e-6 (conv2.weight); sums in another order than candle's.
        assert!(r < 2e-5, "{name}: gradient off by {r:e} of its scale");
        assert!(got.iter().any(|v| *v != 0.0), "{name}: no gradient at all");
    }
}

#[test]
fn gradients_equal_candles_autograd_per_layer() {
    // The thesis's network, with dropout and L2; then EWC's two anchors on top.
    check_gradients(Architecture::default(), 3, 0.8, 1e-4, false);
    check_gradients(Architecture::default(), 2, 0.8, 1e-4, true);
    // A small network without dropout or L2, and with both and a batch of 1.
    check_gradients(tiny(), 5, 1.0, 0.0, false);
    check_gradients(tiny(), 1, 0.5, 1e-3, true);
}

/// Five steps of Adam through the fused step and through candle (autograd, candle's
/// Adam): parameters equal within float32 round-off of the step size, and the network
/// holds the fused parameters after `write_back`.
#[test]
fn steps_equal_candles_training() {
    let dev = Device::Cpu;
    let (a, b) = (
        PilotNet::new(tiny(), 5, &dev).unwrap(),
        PilotNet::new(tiny(), 5, &dev).unwrap(),
    );
    let adam = ParamsAdamW {
        lr: 1e-3,
        weight_decay: 0.0,
        ..ParamsAdamW::default()
    };
    let ewc = ewc_for(&a, 50.0);
    let mut ft = FusedTrainer::new(&a, adam.clone(), 1e-4, Some(&ewc))
        .unwrap()
        .unwrap();
    let mut opt = Adam::new(b.vars(), adam).unwrap();
    let (mut ra, mut rb) = (ChaCha8Rng::seed_from_u64(2), ChaCha8Rng::seed_from_u64(2));
    for step in 0..5u64 {
        let (f, y) = (frames(4, step), labels(4));
        ft.step(&f, &y, 0.8, &mut ra).unwrap();
        let x = lanekeep_policy::images_to_tensor(&f, &dev).unwrap();
        let pred = b
            .forward(
                &x,
                Some(Dropout {
                    keep: 0.8,
                    rng: &mut rb,
                }),
            )
            .unwrap();
        let yt = Tensor::from_slice(&y, 4, &dev).unwrap();
        let mut loss = (pred - yt).unwrap().sqr().unwrap().mean_all().unwrap();
        for (name, v) in b.params() {
            if name.ends_with(".weight") {
                let t = (v.as_tensor().sqr().unwrap().sum_all().unwrap() * 0.5e-4).unwrap();
                loss = (loss + t).unwrap();
            }
        }
        loss = (loss + ewc.penalty(&b).unwrap().unwrap()).unwrap();
        opt.backward_step(&loss).unwrap();
    }
    ft.write_back(&a).unwrap();
    for ((name, va), (_, vb)) in a.params().iter().zip(b.params()) {
        let d = (va.as_tensor() - vb.as_tensor())
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        // Five steps of lr 1e-3 move a parameter by up to 5e-3; round-off in the
        // gradients can flip Adam's normalised step only where a gradient is near 0.
        assert!(d < 1e-4, "{name}: {d:e} apart after five steps");
    }
}
