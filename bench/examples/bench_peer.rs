//! This project's side of the Python comparisons in `bench/` (run by them, measured in the same run).
//!
//! - `dataset OUT.csv`: 45 synthetic demonstrations (3 demonstrators x 15, reach right-bottom),
//!   retargeted and resampled to 1750 points: 78750 rows of t,q1,q2,q3.
//! - `em DATA.csv KMAX TOL MAX_ITER N_INIT`: the EM sweep `train` runs for K = 1..KMAX (k-means++
//!   starts and the warm start from K-1); JSON with each K's seconds, mean log-likelihood and BIC,
//!   and the chosen K.
//! - `gmr MODEL.json QUERIES N`: the model (weights, means, covariances), GMR at the queries N times
//!   over in f64 (lfd) and f32 (firmware-core, K up to 12): JSON with ns per query and the means.

use lfd::gmm::{self, Data, EmConfig, Gmm};
use nalgebra::{DMatrix, DVector};
use serde_json::{Value, json};
use std::time::Instant;

fn read_csv(path: &str) -> Data {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let rows: Vec<[f64; 4]> = text
        .lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            [v[0], v[1], v[2], v[3]]
        })
        .collect();
    Data::from_rows(&rows)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("dataset") => {
            let robot = smart5_urdf::RobotModel::smart5();
            let demos: Vec<_> = lfd::synth::demonstrations(
                &robot,
                lfd::task::Task::Reach(lfd::task::ReachTarget::RightBottom),
                15,
                1,
            )
            .into_iter()
            .map(|(_, d)| {
                lfd::retarget::retarget(&d, &lfd::skeleton::SensorToRobot::default(), &robot)
            })
            .collect();
            let (data, _) = lfd::train::dataset(&demos, lfd::resample::DEFAULT_T);
            let mut s = String::from("t,q1,q2,q3\n");
            for r in data.x.chunks(4) {
                s += &format!("{:.9},{:.9},{:.9},{:.9}\n", r[0], r[1], r[2], r[3]);
            }
            std::fs::write(&args[2], s).expect("write dataset");
        }
        Some("em") => {
            let data = read_csv(&args[2]);
            let kmax: usize = args[3].parse().expect("kmax");
            let cfg = EmConfig {
                tol: args[4].parse().expect("tol"),
                max_iter: args[5].parse().expect("max_iter"),
                n_init: args[6].parse().expect("n_init"),
                ..Default::default()
            };
            let mut rows = Vec::new();
            let t_all = Instant::now();
            let mut best = (f64::INFINITY, 0);
            // the sweep train runs: each K from k-means++ and from the K-1 fit split
            let mut t = Instant::now();
            gmm::sweep(&data, 1..=kmax, &cfg, |k, f| {
                let secs = t.elapsed().as_secs_f64();
                let ll = f.mean_ll();
                let b = gmm::bic(ll, data.n(), k, 4);
                if b < best.0 {
                    best = (b, k);
                }
                rows.push(json!({"k": k, "seconds": secs, "mean_ll": ll, "bic": b, "iterations": f.history.len()}));
                t = Instant::now();
            })
            .expect("sweep");
            println!(
                "{}",
                json!({"total_seconds": t_all.elapsed().as_secs_f64(), "chosen_k": best.1, "rows": rows, "threads": rayon::current_num_threads()})
            );
        }
        Some("gmr") => {
            let m: Value = serde_json::from_str(&std::fs::read_to_string(&args[2]).expect("model"))
                .expect("json");
            let q: Vec<f64> =
                serde_json::from_str(&std::fs::read_to_string(&args[3]).expect("queries"))
                    .expect("json");
            let reps: usize = args[4].parse().expect("n");
            let arr = |v: &Value| -> Vec<f64> {
                v.as_array()
                    .expect("array")
                    .iter()
                    .map(|x| x.as_f64().expect("number"))
                    .collect()
            };
            let weights = arr(&m["weights"]);
            let means: Vec<DVector<f64>> = m["means"]
                .as_array()
                .expect("means")
                .iter()
                .map(|v| DVector::from_vec(arr(v)))
                .collect();
            let covs: Vec<DMatrix<f64>> = m["covariances"]
                .as_array()
                .expect("covs")
                .iter()
                .map(|c| {
                    let rows: Vec<Vec<f64>> = c.as_array().expect("rows").iter().map(arr).collect();
                    DMatrix::from_fn(rows.len(), rows.len(), |r, cc| rows[r][cc])
                })
                .collect();
            let g = Gmm {
                weights,
                means,
                covs,
            };
            let t = Instant::now();
            let mut out64 = Vec::new();
            for _ in 0..reps {
                out64 = q
                    .iter()
                    .map(|&x| {
                        lfd::gmr::regress(&g, 1, &[x])
                            .expect("regress")
                            .mean
                            .as_slice()
                            .to_vec()
                    })
                    .collect();
            }
            let ns64 = t.elapsed().as_secs_f64() * 1e9 / (reps * q.len()) as f64;
            let bytes = lfd::gmr::export(&g, 0.0, 1.0).expect("export");
            // the controller's own GMR (capacity MAX_COMPONENTS) with this model's K
            let fg = firmware_core::ControllerGmr::<3>::from_bytes(&bytes).expect("firmware load");
            let t = Instant::now();
            let mut out32 = Vec::new();
            for _ in 0..reps {
                out32 = q
                    .iter()
                    .map(|&x| {
                        fg.eval(&nalgebra::SVector::<f32, 1>::new(x as f32))
                            .expect("eval")
                            .mean
                            .iter()
                            .map(|v| f64::from(*v))
                            .collect::<Vec<_>>()
                    })
                    .collect();
            }
            let ns32 = t.elapsed().as_secs_f64() * 1e9 / (reps * q.len()) as f64;
            println!(
                "{}",
                json!({"f64_ns_per_query": ns64, "f32_ns_per_query": ns32, "f64_means": out64, "f32_means": out32})
            );
        }
        _ => eprintln!(
            "usage: bench_peer dataset OUT.csv | em DATA.csv KMAX TOL MAX_ITER N_INIT | gmr MODEL.json QUERIES.json N"
        ),
    }
}
