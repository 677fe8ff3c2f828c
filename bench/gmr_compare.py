#!/usr/bin/env python3
"""GMR evaluation: the Python `gmr` package and a NumPy implementation against smart5's f64 (lfd) and
f32 (firmware-core) paths, on the same model and queries, in the same run.

The model: scikit-learn's K-component fit (K = 4, 8, 12) of smart5's synthetic reach data (t, q1..q3).
Queries: 1000 times over the demonstration's span. Prints ns per query for each, the ratios, and the
largest difference of the conditional means from the f64 reference.
"""
import json, os, subprocess, sys, tempfile, time

import numpy as np
from sklearn.mixture import GaussianMixture
from gmr import GMM

PEER = os.environ.get("SMART5_BENCH_PEER", "target/release/examples/bench_peer")

def numpy_gmr(w, mu, cov, x):
    """Vectorised GMR of y on the first dimension at the points x (log-space responsibilities)."""
    mx, my = mu[:, :1], mu[:, 1:]
    sxx, syx = cov[:, :1, :1], cov[:, 1:, :1]
    inv = 1.0 / sxx[:, 0, 0]                                  # (K,)
    d = x[None, :] - mx                                       # (K, N)
    logp = np.log(w)[:, None] - 0.5 * (np.log(2 * np.pi * sxx[:, 0, 0])[:, None] + d * d * inv[:, None])
    logp -= logp.max(axis=0, keepdims=True)
    beta = np.exp(logp)
    beta /= beta.sum(axis=0, keepdims=True)                   # (K, N)
    m = my[:, :, None] + syx[:, :, 0][:, :, None] * (inv[:, None] * d)[:, None, :]   # (K, O, N)
    return np.einsum("kn,kon->no", beta, m)

def main():
    tmp = tempfile.mkdtemp()
    data = os.path.join(tmp, "data.csv")
    subprocess.run([PEER, "dataset", data], check=True)
    X = np.loadtxt(data, delimiter=",", skiprows=1)
    q = np.linspace(X[:, 0].min(), X[:, 0].max(), 1000)
    reps = 20
    print("| K | gmr package ns/query | NumPy ns/query (vectorised) | smart5 f64 ns/query | smart5 f32 ns/query | "
          "gmr / smart5 f32 | NumPy / smart5 f32 | max abs mean diff f32 vs f64 | max abs mean diff gmr vs f64 |")
    print("|---|---|---|---|---|---|---|---|---|")
    for k in (4, 8, 12):
        gm = GaussianMixture(n_components=k, covariance_type="full", random_state=0, reg_covar=1e-6).fit(X)
        model = {"weights": gm.weights_.tolist(), "means": gm.means_.tolist(), "covariances": gm.covariances_.tolist()}
        mp, qp = os.path.join(tmp, f"m{k}.json"), os.path.join(tmp, "q.json")
        json.dump(model, open(mp, "w"))
        json.dump(q.tolist(), open(qp, "w"))
        ours = json.loads(subprocess.run([PEER, "gmr", mp, qp, str(reps)], check=True, capture_output=True, text=True).stdout)
        g = GMM(n_components=k, priors=gm.weights_, means=gm.means_, covariances=gm.covariances_)
        t = time.perf_counter()
        for _ in range(reps):
            ref = g.predict(np.array([0]), q[:, None])
        ns_gmr = (time.perf_counter() - t) * 1e9 / (reps * len(q))
        t = time.perf_counter()
        for _ in range(reps):
            mine = numpy_gmr(gm.weights_, gm.means_, gm.covariances_, q)
        ns_np = (time.perf_counter() - t) * 1e9 / (reps * len(q))
        f64 = np.array(ours["f64_means"]); f32 = np.array(ours["f32_means"])
        assert np.abs(mine - f64).max() < 1e-9, "the NumPy GMR disagrees with smart5's f64 reference"
        print(f"| {k} | {ns_gmr:.0f} | {ns_np:.0f} | {ours['f64_ns_per_query']:.0f} | {ours['f32_ns_per_query']:.0f} | "
              f"{ns_gmr / ours['f32_ns_per_query']:.1f} | {ns_np / ours['f32_ns_per_query']:.1f} | "
              f"{np.abs(f32 - f64).max():.2e} | {np.abs(ref - f64).max():.2e} |")

if __name__ == "__main__":
    sys.exit(main())
