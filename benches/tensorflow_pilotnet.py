#!/usr/bin/env python3
"""The same PilotNet variant as crates/policy (four convolutions, 484,091 parameters) in
TensorFlow (the thesis's framework) on the CPU, timed like `lanekeep bench policy` and
benches/pytorch_pilotnet.py: training images/s at batch 50 (Adam with candle's
hyper-parameters, MSE + l2/2 * sum of squared weights as train.rs adds it, dropout keep
0.8, one `tf.function` step), inference latency at batch 1 and throughput at batches 16
and 50. Medians over repeats. Channels last (NHWC), TensorFlow's CPU layout and ours.
For a side-by-side ratio, in one window:

    python3 -m venv /tmp/tfvenv && /tmp/tfvenv/bin/pip install tensorflow-cpu numpy
    /tmp/tfvenv/bin/python benches/tensorflow_pilotnet.py --threads 2 --json
    cargo run --release -- bench policy --threads 2 --json

(Keep TensorFlow in its own virtualenv, never in the project's dependencies.)
"""
import argparse
import json
import os
import statistics
import time


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--onednn", choices=["on", "off"], default="on",
                    help="TF_ENABLE_ONEDNN_OPTS: TensorFlow turns oneDNN on by default only on some Intel CPUs; "
                         "on this project's AMD machine it is 2x faster on (default), but its batch-1 latency is pathological")
    ap.add_argument("--xla", action="store_true", help="compile the step and inference with XLA (jit_compile)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    os.environ["TF_ENABLE_ONEDNN_OPTS"] = "1" if a.onednn == "on" else "0"
    import tensorflow as tf

    tf.config.threading.set_intra_op_parallelism_threads(a.threads)
    tf.config.threading.set_inter_op_parallelism_threads(a.threads)
    tf.random.set_seed(20180423)
    L = tf.keras.layers
    net = tf.keras.Sequential([
        tf.keras.Input((66, 200, 3)),
        L.Conv2D(24, 5, strides=2, activation="elu"),
        L.Conv2D(36, 5, strides=2, activation="elu"),
        L.Conv2D(48, 5, strides=2, activation="elu"),
        L.Conv2D(64, 3, strides=1, activation="elu"),
        L.Flatten(),
        L.Dense(100, activation="elu"), L.Dropout(0.2),
        L.Dense(50, activation="elu"), L.Dropout(0.2),
        L.Dense(10, activation="elu"), L.Dropout(0.2),
        L.Dense(1),
    ])
    params = int(sum(tf.size(v) for v in net.trainable_variables))
    opt = tf.keras.optimizers.Adam(learning_rate=1e-4, beta_1=0.9, beta_2=0.999, epsilon=1e-8)
    x = tf.random.uniform((50, 66, 200, 3), -1.0, 1.0)
    y = tf.random.uniform((50,), -0.5, 0.5)
    kernels = [v for v in net.trainable_variables if "kernel" in v.name]

    @tf.function(jit_compile=a.xla)
    def step(x, y):
        with tf.GradientTape() as tape:
            pred = tf.squeeze(net(x, training=True), 1)
            loss = tf.reduce_mean(tf.square(pred - y))
            loss += 1e-4 * tf.add_n([tf.nn.l2_loss(k) for k in kernels])
        grads = tape.gradient(loss, net.trainable_variables)
        opt.apply_gradients(zip(grads, net.trainable_variables))
        return loss

    @tf.function(jit_compile=a.xla)
    def infer(x):
        return net(x, training=False)

    for _ in range(3):
        step(x, y).numpy()
    rates = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        for _ in range(a.steps):
            loss = step(x, y)
        loss.numpy()
        rates.append(50 * a.steps / (time.perf_counter() - t0))

    def per_call(batch, repeats):
        xb = x[:batch]
        for _ in range(5):
            infer(xb).numpy()
        out = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            infer(xb).numpy()
            out.append(time.perf_counter() - t0)
        return statistics.median(out)

    report = {
        "framework": f"tensorflow {tf.__version__}",
        "threads": a.threads,
        "xla": a.xla,
        "onednn": a.onednn,
        "parameters": params,
        "train_img_per_s": statistics.median(rates),
        "infer_b1_ms": per_call(1, a.repeat * 10) * 1e3,
        "infer_b16_img_per_s": 16 / per_call(16, a.repeat * 3),
        "infer_b50_img_per_s": 50 / per_call(50, a.repeat * 3),
    }
    if a.json:
        print(json.dumps(report, indent=2))
    else:
        for k, v in report.items():
            print(f"{k:22} {v}")


if __name__ == "__main__":
    main()
