#!/usr/bin/env python3
"""EM training: scikit-learn's GaussianMixture against smart5's lfd, on the same data, in the same run.

Data: 45 synthetic demonstrations x 1750 points x D = 4 (t, q1, q2, q3), written by smart5's
bench_peer example. Both fit K = 1..10 with full covariances, tol 1e-3, max_iter 100, n_init 1,
reg_covar 1e-6, and choose K by BIC (Eq. 8 on every point, as scikit-learn counts). smart5 runs the
sweep `smart5 train` runs (each K from greedy k-means++ and from the K-1 fit split, the winner
polished). Prints a Markdown table: time per K for each, the ratio, the final mean log-likelihood
each reaches and their difference, each one's chosen K, and whether smart5's log-likelihood is at
least scikit-learn's (within 1e-3) at every K.
"""
import json, os, subprocess, sys, tempfile, time

import numpy as np
from sklearn.mixture import GaussianMixture

PEER = os.environ.get("SMART5_BENCH_PEER", "target/release/examples/bench_peer")
KMAX, TOL, MAX_ITER, N_INIT = 10, 1e-3, 100, 1

def main():
    tmp = tempfile.mkdtemp()
    data_path = os.path.join(tmp, "data.csv")
    subprocess.run([PEER, "dataset", data_path], check=True)
    X = np.loadtxt(data_path, delimiter=",", skiprows=1)
    ours = json.loads(subprocess.run([PEER, "em", data_path, str(KMAX), str(TOL), str(MAX_ITER), str(N_INIT)],
                                     check=True, capture_output=True, text=True).stdout)
    sk = []
    t_all = time.perf_counter()
    for k in range(1, KMAX + 1):
        t = time.perf_counter()
        gm = GaussianMixture(n_components=k, covariance_type="full", tol=TOL, max_iter=MAX_ITER, n_init=N_INIT,
                             reg_covar=1e-6, random_state=0).fit(X)
        secs = time.perf_counter() - t
        sk.append({"k": k, "seconds": secs, "mean_ll": gm.score(X), "bic": gm.bic(X) / 2.0, "iterations": gm.n_iter_})
    sk_total = time.perf_counter() - t_all
    sk_k = min(sk, key=lambda r: r["bic"])["k"]
    print(f"Data: {X.shape[0]} points x D = {X.shape[1]}; sklearn threads: numpy's BLAS, smart5: {ours['threads']} rayon threads\n")
    print("| K | scikit-learn s | smart5 s | time ratio sklearn/smart5 | sklearn mean loglik | smart5 mean loglik | smart5 - sklearn | sklearn iter | smart5 iter |")
    print("|---|---|---|---|---|---|---|---|---|")
    worst = float("inf")
    for a, b in zip(sk, ours["rows"]):
        diff = b["mean_ll"] - a["mean_ll"]
        worst = min(worst, diff)
        print(f"| {a['k']} | {a['seconds']:.3f} | {b['seconds']:.3f} | {a['seconds'] / b['seconds']:.2f} | "
              f"{a['mean_ll']:.4f} | {b['mean_ll']:.4f} | {diff:+.4f} | {a['iterations']} | {b['iterations']} |")
    print(f"| all | {sk_total:.3f} | {ours['total_seconds']:.3f} | {sk_total / ours['total_seconds']:.2f} | | | | | |")
    print(f"\nChosen K by BIC (Eq. 8, every point): scikit-learn {sk_k}, smart5 {ours['chosen_k']}. "
          f"smart5's mean log-likelihood at least scikit-learn's (within 1e-3) at every K: "
          f"{'yes' if worst >= -1e-3 else 'NO'} (worst difference {worst:+.4f}).")

if __name__ == "__main__":
    sys.exit(main())
