//! The learner: custom kernels against candle's stock ops, EWC against hand computation,
//! forgetting with and without EWC, checkpoints, determinism.

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::{Device, Tensor, Var};
use lanekeep_policy::model::ConvSpec;
use lanekeep_policy::ops::ConvElu;
use lanekeep_policy::{
    Anchor, Architecture, Ewc, EwcMode, Examples, FRAME_BYTES, FisherKind, PilotNet, TrainConfig,
    diagonal_fisher, evaluate_mse, load_checkpoint, save_checkpoint, train,
};

fn data(n: usize, seed: u32) -> Vec<f32> {
    (0..n)
        .map(|i| {
            (((i as u32).wrapping_mul(2_654_435_761) ^ seed.wrapping_mul(40503)) % 2000) as f32
                / 1000.0
                - 1.0
        })
        .collect()
}

fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// A small network for fast tests: one strided convolution and one hidden layer.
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
        hidden: vec![8],
        normalisation: "x / 127.5 - 1".into(),
    }
}

#[test]
fn custom_conv_equals_candle_stock_ops_forward_and_backward() {
    let dev = Device::Cpu;
    // (H - k) % s == (W - k) % s so candle's own strided backward is correct here.
    for (n, h, w, c, k, ks, s) in [
        (2, 11, 15, 3, 4, 5, 2),
        (1, 9, 9, 2, 3, 3, 1),
        (3, 13, 17, 4, 5, 5, 2),
    ] {
        let x = Var::from_tensor(
            &Tensor::from_vec(data(n * h * w * c, 1), (n, h, w, c), &dev).unwrap(),
        )
        .unwrap();
        let wt = Var::from_tensor(
            &Tensor::from_vec(data(k * ks * ks * c, 2), (k, ks, ks, c), &dev).unwrap(),
        )
        .unwrap();
        let b = Var::from_tensor(&Tensor::from_vec(data(k, 3), k, &dev).unwrap()).unwrap();
        let ours = x
            .apply_op3(
                &wt,
                &b,
                ConvElu {
                    stride: s,
                    elu: true,
                    need_dx: true,
                },
            )
            .unwrap();
        let xc = x.permute((0, 3, 1, 2)).unwrap();
        let wc = wt.permute((0, 3, 1, 2)).unwrap();
        let stock = xc
            .conv2d(&wc, 0, s, 1, 1)
            .unwrap()
            .broadcast_add(&b.reshape((1, k, 1, 1)).unwrap())
            .unwrap()
            .elu(1.0)
            .unwrap()
            .permute((0, 2, 3, 1))
            .unwrap();
        assert_eq!(ours.dims(), stock.dims());
        assert!(max_diff(&ours, &stock) < 1e-4, "forward differs");
        // A loss that weights every output differently.
        let g = Tensor::from_vec(data(ours.elem_count(), 4), ours.dims(), &dev).unwrap();
        let ga = (&ours * &g).unwrap().sum_all().unwrap().backward().unwrap();
        let gb = (&stock * &g)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        for (name, v) in [("x", &x), ("w", &wt), ("b", &b)] {
            let (a, bb) = (
                ga.get(v.as_tensor()).unwrap(),
                gb.get(v.as_tensor()).unwrap(),
            );
            assert!(
                max_diff(a, bb) < 1e-3,
                "gradient of {name} differs by {}",
                max_diff(a, bb)
            );
        }
    }
    // The first layer skips its input gradient.
    let x =
        Var::from_tensor(&Tensor::from_vec(data(2 * 9 * 9 * 3, 5), (2, 9, 9, 3), &dev).unwrap())
            .unwrap();
    let wt =
        Var::from_tensor(&Tensor::from_vec(data(2 * 3 * 3 * 3, 6), (2, 3, 3, 3), &dev).unwrap())
            .unwrap();
    let b = Var::from_tensor(&Tensor::zeros(2, candle_core::DType::F32, &dev).unwrap()).unwrap();
    let y = x
        .apply_op3(
            &wt,
            &b,
            ConvElu {
                stride: 1,
                elu: true,
                need_dx: false,
            },
        )
        .unwrap();
    let g = y.sum_all().unwrap().backward().unwrap();
    assert!(g.get(x.as_tensor()).is_none());
    assert!(g.get(wt.as_tensor()).is_some());
}

#[test]
fn ewc_penalty_and_gradient_match_a_hand_computation() {
    let dev = Device::Cpu;
    let net = PilotNet::new(tiny(), 3, &dev).unwrap();
    let lambda = 7.0;
    let mut fisher = BTreeMap::new();
    let mut anchor = BTreeMap::new();
    for (k, (name, v)) in net.params().iter().enumerate() {
        let n = v.elem_count();
        let f: Vec<f32> = data(n, 10 + k as u32).iter().map(|x| x.abs()).collect();
        fisher.insert(name.clone(), Tensor::from_vec(f, v.dims(), &dev).unwrap());
        anchor.insert(
            name.clone(),
            Tensor::from_vec(data(n, 50 + k as u32), v.dims(), &dev).unwrap(),
        );
    }
    let mut ewc = Ewc::new(lambda, EwcMode::PerTask).unwrap();
    ewc.anchors.push(Anchor {
        fisher: fisher.clone(),
        params: anchor.clone(),
    });
    let p = ewc.penalty(&net).unwrap().unwrap();
    let mut want = 0.0f64;
    for (name, v) in net.params() {
        let th = v
            .as_tensor()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let f = fisher[name]
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let a = anchor[name]
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        want += th
            .iter()
            .zip(&f)
            .zip(&a)
            .map(|((t, f), a)| f64::from(*f) * f64::from(t - a).powi(2))
            .sum::<f64>();
    }
    want *= lambda / 2.0;
    let got = f64::from(p.to_scalar::<f32>().unwrap());
    assert!((got - want).abs() < 1e-4 * want, "{got} vs {want}");
    // d/dtheta = lambda * F * (theta - theta*).
    let grads = p.backward().unwrap();
    for (name, v) in net.params() {
        let g = grads.get(v.as_tensor()).unwrap();
        let expect = ((v.as_tensor() - &anchor[name]).unwrap() * &fisher[name]).unwrap() * lambda;
        assert!(max_diff(g, &expect.unwrap()) < 1e-4, "{name}");
    }
    // Two tasks: the penalties add.
    ewc.anchors.push(Anchor {
        fisher,
        params: anchor,
    });
    let two = f64::from(
        ewc.penalty(&net)
            .unwrap()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap(),
    );
    assert!((two - 2.0 * want).abs() < 1e-4 * want);
}

/// Task `t` draws a bright vertical bar whose column encodes the label, in channel `t`.
fn task(t: usize, n: usize, seed: u32) -> (Vec<u8>, Vec<f32>) {
    let mut frames = vec![20u8; n * FRAME_BYTES];
    let mut labels = Vec::with_capacity(n);
    for (i, y) in data(n, seed).into_iter().enumerate() {
        let col = ((y + 1.0) * 0.5 * 180.0) as usize + 10;
        let img = &mut frames[i * FRAME_BYTES..(i + 1) * FRAME_BYTES];
        for row in 0..66 {
            for c in col.saturating_sub(4)..col + 4 {
                img[(row * 200 + c) * 3 + t] = 230;
            }
        }
        // Task 1's labels run the other way: the same bar means the opposite command.
        labels.push(if t == 0 { y * 0.5 } else { -y * 0.5 });
    }
    (frames, labels)
}

#[test]
fn ewc_forgets_less_than_naive_fine_tuning() {
    let dev = Device::Cpu;
    let (fa, la) = task(0, 150, 1);
    let (fb, lb) = task(1, 150, 2);
    let a = Examples {
        frames: &fa,
        labels: &la,
    };
    let b = Examples {
        frames: &fb,
        labels: &lb,
    };
    let cfg = TrainConfig {
        epochs: 40,
        learning_rate: 3e-3,
        validation_fraction: 0.0,
        keep_prob: 1.0,
        ..TrainConfig::default()
    };
    let base = PilotNet::new(tiny(), 7, &dev).unwrap();
    train(&base, &a, &cfg, None, |_, _| {}).unwrap();
    let after_a = evaluate_mse(&base, &a, 50).unwrap();
    let fisher = diagonal_fisher(
        &base,
        &fa[..80 * FRAME_BYTES],
        &la[..80],
        FisherKind::Output,
    )
    .unwrap();
    let snapshot = base.snapshot().unwrap();

    let naive = PilotNet::new(tiny(), 7, &dev).unwrap();
    naive.assign(&snapshot).unwrap();
    train(&naive, &b, &cfg, None, |_, _| {}).unwrap();
    let naive_a = evaluate_mse(&naive, &a, 50).unwrap();

    let protected = PilotNet::new(tiny(), 7, &dev).unwrap();
    protected.assign(&snapshot).unwrap();
    let mut ewc = Ewc::new(1000.0, EwcMode::PerTask).unwrap();
    ewc.consolidate(&protected, fisher).unwrap();
    train(&protected, &b, &cfg, Some(&ewc), |_, _| {}).unwrap();
    let ewc_a = evaluate_mse(&protected, &a, 50).unwrap();
    let ewc_b = evaluate_mse(&protected, &b, 50).unwrap();
    let var_a = la.iter().map(|y| f64::from(*y).powi(2)).sum::<f64>() / la.len() as f64;
    eprintln!(
        "task A MSE: after A {after_a:.4}, naive after B {naive_a:.4}, EWC after B {ewc_a:.4} (B {ewc_b:.4}); label variance {var_a:.4}"
    );
    assert!(after_a < 0.3 * var_a, "task A was not learned: {after_a}");
    assert!(
        naive_a > 2.0 * after_a,
        "naive fine-tuning did not forget: {naive_a} vs {after_a}"
    );
    assert!(
        ewc_a < 0.5 * naive_a,
        "EWC did not forget measurably less: {ewc_a} vs naive {naive_a}"
    );
}

#[test]
fn a_huge_lambda_keeps_the_parameters_at_the_anchor() {
    let dev = Device::Cpu;
    let (f, l) = task(0, 100, 3);
    let ex = Examples {
        frames: &f,
        labels: &l,
    };
    let cfg = TrainConfig {
        epochs: 10,
        learning_rate: 1e-3,
        validation_fraction: 0.0,
        ..TrainConfig::default()
    };
    let deviation = |ewc: Option<&Ewc>| {
        let net = PilotNet::new(tiny(), 11, &dev).unwrap();
        let before = net.snapshot().unwrap();
        let mut e = ewc.cloned();
        if let Some(e) = e.as_mut() {
            let ones = before
                .iter()
                .map(|(k, t)| (k.clone(), t.ones_like().unwrap()))
                .collect();
            e.consolidate(&net, ones).unwrap();
        }
        train(&net, &ex, &cfg, e.as_ref(), |_, _| {}).unwrap();
        net.params()
            .iter()
            .map(|(n, v)| max_diff(v.as_tensor(), &before[n]))
            .fold(0.0f32, f32::max)
    };
    let free = deviation(None);
    let held = deviation(Some(&Ewc::new(1e9, EwcMode::PerTask).unwrap()));
    eprintln!("max deviation from the start: free {free}, lambda 1e9 {held}");
    // Adam moves each parameter by about lr per step; the anchor pulls it straight back.
    assert!(
        free > 5e-3,
        "without EWC the parameters should move: {free}"
    );
    assert!(held < 3e-3, "with lambda 1e9 they should stay put: {held}");
}

#[test]
fn online_ewc_keeps_one_anchor_with_a_decayed_fisher() {
    let dev = Device::Cpu;
    let net = PilotNet::new(tiny(), 5, &dev).unwrap();
    let ones: BTreeMap<String, Tensor> = net
        .params()
        .iter()
        .map(|(n, v)| (n.clone(), v.as_tensor().ones_like().unwrap()))
        .collect();
    let mut e = Ewc::new(1.0, EwcMode::Online { gamma: 0.5 }).unwrap();
    for _ in 0..3 {
        e.consolidate(&net, ones.clone()).unwrap();
    }
    assert_eq!(e.anchors.len(), 1);
    // 1 -> 1.5 -> 1.75.
    let f = e.anchors[0].fisher["fc1.bias"].to_vec1::<f32>().unwrap();
    assert!(f.iter().all(|v| (v - 1.75).abs() < 1e-6));
    let mut per_task = Ewc::new(1.0, EwcMode::PerTask).unwrap();
    for _ in 0..3 {
        per_task.consolidate(&net, ones.clone()).unwrap();
    }
    assert_eq!(per_task.bytes(), 3 * e.bytes());
    assert!(Ewc::new(1.0, EwcMode::Online { gamma: 1.5 }).is_err());
}

fn bits(net: &PilotNet) -> Vec<u32> {
    net.params()
        .iter()
        .flat_map(|(_, v)| {
            v.as_tensor()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
        })
        .map(f32::to_bits)
        .collect()
}

#[test]
fn training_is_bit_deterministic_whatever_the_thread_count() {
    let dev = Device::Cpu;
    let (f, l) = task(0, 60, 9);
    let ex = Examples {
        frames: &f,
        labels: &l,
    };
    let cfg = TrainConfig {
        epochs: 2,
        batch_size: 20,
        ..TrainConfig::default()
    };
    let run = |threads: usize, seed: u64| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let net = PilotNet::new(Architecture::default(), 1, &dev).unwrap();
            let r = train(&net, &ex, &TrainConfig { seed, ..cfg }, None, |_, _| {}).unwrap();
            (bits(&net), r.validation_mse)
        })
    };
    let (a, va) = run(1, 5);
    let (b, vb) = run(2, 5);
    assert_eq!(a, b, "training differs between 1 and 2 threads");
    assert_eq!(va, vb);
    let (c, _) = run(2, 6);
    assert_ne!(a, c, "another seed should train differently");
}

#[test]
fn a_frames_output_is_the_same_alone_and_in_any_batch() {
    let dev = Device::Cpu;
    let net = PilotNet::new(Architecture::default(), 3, &dev).unwrap();
    let (f, _) = task(1, 50, 4);
    let alone: Vec<u32> = f
        .chunks_exact(FRAME_BYTES)
        .map(|x| net.predict(x).unwrap()[0].to_bits())
        .collect();
    // Alone on a worker of a pool with a thread to spare, a frame's convolutions are
    // split in halves between them.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let alone_split: Vec<u32> = pool.install(|| {
        f.chunks_exact(FRAME_BYTES)
            .map(|x| net.predict(x).unwrap()[0].to_bits())
            .collect()
    });
    assert_eq!(alone_split, alone, "one frame at a time on a pool of 2");
    for n in [9, 16, 50] {
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let batch: Vec<u32> = pool.install(|| {
                net.predict(&f[..n * FRAME_BYTES])
                    .unwrap()
                    .iter()
                    .map(|v| v.to_bits())
                    .collect()
            });
            assert_eq!(batch, alone[..n], "batch of {n} on {threads} thread(s)");
        }
    }
    // The batch is not trivially constant.
    assert!(alone.iter().any(|&b| b != alone[0]));
}

/// `predict` runs frames through buffers of its own on the CPU, not through candle's
/// tensors: each frame's output must be candle's forward pass on that frame to the bit,
/// for the thesis's network and for one with other layer counts and no hidden layer.
#[test]
fn predict_is_candles_forward_pass_to_the_bit() {
    let dev = Device::Cpu;
    let no_hidden = Architecture {
        hidden: Vec::new(),
        ..tiny()
    };
    let mut wide = tiny();
    wide.hidden = vec![8, 5, 3];
    for (arch, seed) in [
        (Architecture::default(), 3),
        (tiny(), 5),
        (no_hidden, 6),
        (wide, 7),
    ] {
        let net = PilotNet::new(arch.clone(), seed, &dev).unwrap();
        let (f, _) = task(2, 12, seed as u32);
        let fast: Vec<u32> = net
            .predict(&f)
            .unwrap()
            .iter()
            .map(|v| v.to_bits())
            .collect();
        let candle: Vec<u32> = f
            .chunks_exact(FRAME_BYTES)
            .map(|x| {
                let t = lanekeep_policy::images_to_tensor(x, &dev).unwrap();
                net.forward(&t, None).unwrap().to_vec1::<f32>().unwrap()[0].to_bits()
            })
            .collect();
        assert_eq!(fast, candle, "{}", arch.name);
        assert!(
            fast.iter().any(|&b| b != fast[0]),
            "{}: constant output",
            arch.name
        );
    }
    // Input that is not whole frames is refused, as before.
    let net = PilotNet::new(tiny(), 1, &dev).unwrap();
    assert!(net.predict(&[0u8; FRAME_BYTES + 1]).is_err());
    assert!(net.predict(&[]).is_err());
}

#[test]
fn checkpoints_round_trip_bit_exactly_and_refuse_bad_files() {
    let dev = Device::Cpu;
    let dir = std::env::temp_dir().join(format!("lanekeep-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let net = PilotNet::new(Architecture::default(), 42, &dev).unwrap();
    let (f, l) = task(0, 80, 4);
    let fisher = diagonal_fisher(&net, &f, &l, FisherKind::Empirical).unwrap();
    let mut ewc = Ewc::new(5000.0, EwcMode::PerTask).unwrap();
    ewc.consolidate(&net, fisher).unwrap();
    let path = dir.join("model");
    save_checkpoint(&path, &net, Some(&ewc), serde_json::json!({"iteration": 3})).unwrap();
    let ck = load_checkpoint(&path, &dev).unwrap();
    assert_eq!(bits(&ck.net), bits(&net));
    assert_eq!(ck.info["iteration"], 3);
    let e = ck.ewc.unwrap();
    assert_eq!(e.anchors.len(), 1);
    let a = e
        .penalty(&net)
        .unwrap()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert_eq!(a, 0.0, "the anchor is the saved parameters");
    assert_eq!(
        e.anchors[0].fisher["conv1.weight"]
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap(),
        ewc.anchors[0].fisher["conv1.weight"]
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    );
    assert_eq!(
        net.predict(&f[..FRAME_BYTES]).unwrap(),
        ck.net.predict(&f[..FRAME_BYTES]).unwrap()
    );

    // A corrupt weights file.
    let w = dir.join("model.safetensors");
    let good = std::fs::read(&w).unwrap();
    let mut bad = good.clone();
    let k = bad.len() - 100;
    bad[k] ^= 0x55;
    std::fs::write(&w, &bad).unwrap();
    let err = load_checkpoint(&path, &dev).unwrap_err().to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("checksum"),
        "{err}"
    );
    std::fs::write(&w, &good).unwrap();
    // Weights of another shape (a tiny network saved under the same name).
    let other = PilotNet::new(tiny(), 1, &dev).unwrap();
    save_checkpoint(&dir.join("tiny"), &other, None, serde_json::json!({})).unwrap();
    let meta = std::fs::read_to_string(dir.join("model.json")).unwrap();
    let tiny_meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("tiny.json")).unwrap()).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&meta).unwrap();
    m["weights_crc32"] = tiny_meta["weights_crc32"].clone();
    std::fs::write(dir.join("model.json"), m.to_string()).unwrap();
    std::fs::copy(dir.join("tiny.safetensors"), &w).unwrap();
    let err = load_checkpoint(&path, &dev).unwrap_err().to_string();
    assert!(
        err.contains("model.safetensors") && (err.contains("shape") || err.contains("missing")),
        "{err}"
    );
    // Not a checkpoint at all.
    std::fs::write(dir.join("model.json"), "{}").unwrap();
    assert!(
        load_checkpoint(&path, &dev)
            .unwrap_err()
            .to_string()
            .contains("model.json")
    );
    assert!(
        load_checkpoint(&dir.join("absent"), &dev)
            .unwrap_err()
            .to_string()
            .contains("absent.json")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Saves the tiny network as `dir/NAME` and returns its JSON as a value to edit.
fn saved_tiny(dir: &Path, name: &str) -> serde_json::Value {
    let net = PilotNet::new(tiny(), 1, &Device::Cpu).unwrap();
    save_checkpoint(&dir.join(name), &net, None, serde_json::json!({})).unwrap();
    serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap())
        .unwrap()
}

#[test]
fn a_checkpoint_is_validated_before_a_network_is_built_from_it() {
    let dev = Device::Cpu;
    let dir = std::env::temp_dir().join(format!("lanekeep-ckpt-limits-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Architecture values that used to divide by zero, overflow or abort: each is an error
    // naming the file, the field and the limit.
    let cases: Vec<(&str, serde_json::Value, &str)> = vec![
        ("/architecture/convs/0/stride", 0.into(), "convs[0].stride"),
        (
            "/architecture/convs/0/kernel",
            1000.into(),
            "convs[0].kernel",
        ),
        ("/architecture/convs/1/kernel", 12.into(), "does not fit"),
        (
            "/architecture/convs/0/filters",
            1_000_000_000u64.into(),
            "convs[0].filters",
        ),
        (
            "/architecture/hidden/0",
            (usize::MAX / 2).into(),
            "hidden[0]",
        ),
        (
            "/architecture/convs",
            serde_json::json!([]),
            "architecture.convs",
        ),
        ("/parameter_count", 7.into(), "parameter_count"),
    ];
    for (pointer, value, want) in cases {
        let mut m = saved_tiny(&dir, "m");
        *m.pointer_mut(pointer).unwrap() = value;
        std::fs::write(dir.join("m.json"), m.to_string()).unwrap();
        let e = load_checkpoint(&dir.join("m"), &dev)
            .unwrap_err()
            .to_string();
        assert!(e.contains("m.json") && e.contains(want), "{pointer}: {e}");
    }
    // An EWC section with a billion anchors is refused before any is looked for.
    let mut m = saved_tiny(&dir, "m");
    m["ewc"] = serde_json::json!({"lambda": 5000.0, "mode": {"mode": "per_task"}, "anchors": 1_000_000_000u64});
    std::fs::write(dir.join("m.json"), m.to_string()).unwrap();
    let e = load_checkpoint(&dir.join("m"), &dev)
        .unwrap_err()
        .to_string();
    assert!(e.contains("ewc.anchors") && e.contains("limit"), "{e}");

    // A network of NaNs (saved with a valid checksum) is refused, naming the tensor.
    let net = PilotNet::new(tiny(), 1, &dev).unwrap();
    let mut values = std::collections::BTreeMap::new();
    for (n, v) in net.params() {
        let t = if n == "fc1.weight" {
            (v.as_tensor() * f64::NAN).unwrap()
        } else {
            v.as_tensor().copy().unwrap()
        };
        values.insert(n.clone(), t);
    }
    net.assign(&values).unwrap();
    save_checkpoint(&dir.join("nan"), &net, None, serde_json::json!({})).unwrap();
    let e = load_checkpoint(&dir.join("nan"), &dev)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("nan.safetensors") && e.contains("fc1.weight") && e.contains("finite"),
        "{e}"
    );
    // A weights file far larger than its architecture can need is not read.
    let m = saved_tiny(&dir, "big");
    let f = std::fs::File::create(dir.join("big.safetensors")).unwrap();
    f.set_len(64 << 20).unwrap();
    drop((f, m));
    let e = load_checkpoint(&dir.join("big"), &dev)
        .unwrap_err()
        .to_string();
    assert!(e.contains("big.safetensors") && e.contains("limit"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

    /// Whatever the two files of a checkpoint hold, loading returns a value or an error:
    /// never a panic, an abort or an allocation beyond the limits.
    #[test]
    fn any_checkpoint_bytes_load_or_fail_cleanly(
        flips in proptest::collection::vec((0usize..4096, proptest::prelude::any::<u8>()), 0..8),
        cut in 0usize..8192,
        weights in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..256),
    ) {
        let net = PilotNet::new(tiny(), 1, &Device::Cpu).unwrap();
        let dir = std::env::temp_dir().join(format!("lanekeep-ckpt-prop-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        save_checkpoint(&dir.join("p"), &net, None, serde_json::json!({})).unwrap();
        let mut json = std::fs::read(dir.join("p.json")).unwrap();
        for (at, byte) in flips {
            let n = json.len();
            json[at % n] = byte;
        }
        json.truncate(cut.max(1));
        let text = String::from_utf8_lossy(&json);
        let _ = lanekeep_policy::checkpoint_from_bytes(
            &text,
            &weights,
            Path::new("p.json"),
            Path::new("p.safetensors"),
            &Device::Cpu,
        );
        let good = std::fs::read(dir.join("p.safetensors")).unwrap();
        // Every case writes the same two files again: none is left in the temp dir.
        std::fs::remove_dir_all(&dir).unwrap();
        let _ = lanekeep_policy::checkpoint_from_bytes(
            &text,
            &good,
            Path::new("p.json"),
            Path::new("p.safetensors"),
            &Device::Cpu,
        );
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]

    /// Any numbers at all in an architecture: validation accepts or refuses them without
    /// a panic or an overflow, and what it accepts has a parameter count within the limit.
    #[test]
    fn any_architecture_is_validated_without_overflow(
        convs in proptest::collection::vec(
            (proptest::prelude::any::<usize>(), 0usize..40, proptest::prelude::any::<usize>()),
            0..10,
        ),
        hidden in proptest::collection::vec(proptest::prelude::any::<usize>(), 0..10),
    ) {
        let arch = Architecture {
            name: "p".into(),
            convs: convs
                .into_iter()
                .map(|(f, k, s)| ConvSpec { filters: f % 2048, kernel: k, stride: s % 16 })
                .collect(),
            hidden: hidden.into_iter().map(|h| h % 40_000).collect(),
            normalisation: String::new(),
        };
        if arch.validate().is_ok() {
            proptest::prop_assert!(
                arch.parameter_count() <= lanekeep_policy::model::limits::MAX_PARAMETERS
            );
        }
    }
}

#[test]
fn the_fuzzers_checkpoint_seed_is_a_valid_checkpoint() {
    // fuzz/seeds/checkpoint/tiny: JSON, one 0xff byte, safetensors. If the format changes,
    // regenerate it, or the fuzzer starts from inputs that never get past the first check.
    let seed = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/checkpoint/tiny"),
    )
    .unwrap();
    let cut = seed.iter().position(|&b| b == 0xff).unwrap();
    let ck = lanekeep_policy::checkpoint_from_bytes(
        std::str::from_utf8(&seed[..cut]).unwrap(),
        &seed[cut + 1..],
        Path::new("tiny.json"),
        Path::new("tiny.safetensors"),
        &Device::Cpu,
    )
    .unwrap();
    assert_eq!(ck.net.architecture().parameter_count(), 4515);
}
