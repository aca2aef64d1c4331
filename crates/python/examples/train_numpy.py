"""Behaviour cloning with numpy alone: fit a ridge-regression steering policy to a
dataset from `lanekeep record`, then let it drive in the environment.

    lanekeep record --track tracks/train1.toml --samples 901 --out /tmp/demo
    python crates/python/examples/train_numpy.py /tmp/demo tracks/train1.toml

The policy sees only the camera (a coarse grey image of the 66x200 input); the expert's
command in ``info`` is used to score it, never to steer.
"""

import argparse

import numpy as np

import lanekeep


def features(frames: np.ndarray) -> np.ndarray:
    """(N, 66, 200, 3) uint8 frames -> (N, 11 * 25 + 1): grey 6x8 blocks and a bias."""
    n = frames.shape[0]
    grey = frames.astype(np.float32).mean(axis=3) / 255.0
    blocks = grey[:, :66, :200].reshape(n, 11, 6, 25, 8).mean(axis=(2, 4))
    return np.concatenate([blocks.reshape(n, -1), np.ones((n, 1), np.float32)], axis=1)


def fit(x: np.ndarray, y: np.ndarray, ridge: float) -> np.ndarray:
    a = x.T.astype(np.float64) @ x + ridge * np.eye(x.shape[1])
    return np.linalg.solve(a, x.T.astype(np.float64) @ y)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", help="a dataset folder (lanekeep record --out)")
    ap.add_argument("track", help="the track to drive on")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--ridge", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    ds = lanekeep.read_dataset(args.dataset)
    x, y = features(ds.frames), ds.labels.astype(np.float64)
    # Hold out every fifth frame to report how well the fit generalises.
    held = np.arange(len(y)) % 5 == 4
    w = fit(x[~held], y[~held], args.ridge)
    mse = lambda m: float(np.mean((x[m] @ w - y[m]) ** 2))  # noqa: E731
    print(f"{len(y)} frames; train MSE {mse(~held):.5f}, held-out MSE {mse(held):.5f}")
    w = fit(x, y, args.ridge)

    env = lanekeep.LaneKeepEnv(args.track, seed=args.seed)
    for episode in range(args.episodes):
        obs, info = env.reset()
        errors = []
        while True:
            steer = float(features(obs[None])[0] @ w)
            errors.append(steer - info["expert_action"])
            obs, _, terminated, truncated, info = env.step(steer)
            if terminated or truncated:
                break
        print(
            f"episode {episode}: {info['progress_m']:.0f} of {info['track_length_m']:.0f} m, "
            f"{info['end']}; steering MSE against the expert {np.mean(np.square(errors)):.5f}"
        )


if __name__ == "__main__":
    main()
