//! The paper's protocol: learn from the first n of random orderings of the demonstrations, run
//! randomised reproductions, and read the success rate p(n) with Wilson intervals.

use crate::{ExperimentError, Outcome, Tamper, Variation, reproduce};
use lfd::retarget::JointTrajectory;
use lfd::task::Task;
use lfd::train::{TrainConfig, train};
use rand::seq::SliceRandom;
use rand::{SeedableRng, rngs::StdRng};
use rayon::prelude::*;
use smart5_urdf::RobotModel;

/// The training the experiments use: the seed paper's protocol, each demonstration on its own
/// clock (no time alignment); otherwise `smart5 train`'s defaults.
pub fn paper_training() -> TrainConfig {
    TrainConfig {
        align: lfd::align::Align::None,
        ..TrainConfig::default()
    }
}

/// Learn a model from demonstrations: (model file bytes, K).
pub fn learn(
    demos: &[JointTrajectory],
    cfg: &TrainConfig,
) -> Result<(Vec<u8>, usize), ExperimentError> {
    if demos.is_empty() {
        return Err(ExperimentError::NoDemonstrations);
    }
    let t = train(demos, cfg, |_| {})?;
    Ok((t.model_file()?, t.k()))
}

/// Wilson score 95 % interval of k successes in n.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * ((p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt()) / d;
    ((c - h).max(0.0), (c + h).min(1.0))
}

/// One point of a learning curve: n demonstrations, successes of reproductions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    /// Demonstrations learned from.
    pub n: usize,
    /// Successful reproductions.
    pub successes: usize,
    /// Reproductions.
    pub runs: usize,
}

impl CurvePoint {
    /// Success rate.
    pub fn p(&self) -> f64 {
        self.successes as f64 / self.runs.max(1) as f64
    }
}

/// The smallest n with p(m) >= 0.95 for every m >= n on the curve (None: not within it).
pub fn needed(curve: &[CurvePoint]) -> Option<usize> {
    let mut at = None;
    for c in curve.iter().rev() {
        if c.p() >= 0.95 {
            at = Some(c.n);
        } else {
            break;
        }
    }
    at
}

/// Settings of the protocol.
#[derive(Clone, Debug)]
pub struct Protocol {
    /// Largest n learned from.
    pub n_max: usize,
    /// Randomised reproductions per n.
    pub reproductions: usize,
    /// Training settings.
    pub train: TrainConfig,
    /// Seed.
    pub seed: u64,
}

/// p(n) for n = 1..=n_max over the demonstrations taken in `order` (each n learned afresh and
/// reproduced with random variations). `curve` names the curve (its ordering, and whose
/// demonstrations): each curve draws its own variations at each n, so the orderings of one
/// experiment do not all meet the same worlds. Runs on all cores.
pub fn learning_curve(
    robot: &RobotModel,
    t: Task,
    demos: &[JointTrajectory],
    order: &[usize],
    p: &Protocol,
    curve: u64,
) -> Result<Vec<CurvePoint>, ExperimentError> {
    let n_max = p.n_max.min(order.len());
    (1..=n_max)
        .into_par_iter()
        .map(|n| {
            let picked: Vec<JointTrajectory> =
                order[..n].iter().map(|&i| demos[i].clone()).collect();
            let model = match learn(&picked, &p.train) {
                Ok((m, _)) => m,
                // a model that cannot be learned reproduces nothing
                Err(ExperimentError::Train(_)) => {
                    return Ok(CurvePoint {
                        n,
                        successes: 0,
                        runs: p.reproductions,
                    });
                }
                Err(e) => return Err(e),
            };
            let mut rng = StdRng::seed_from_u64(
                p.seed
                    ^ (n as u64).wrapping_mul(0x9E37_79B9)
                    ^ curve.wrapping_mul(0xD1B5_4A32_D192_ED03),
            );
            let mut successes = 0;
            for _ in 0..p.reproductions {
                let v = Variation::draw(&mut rng);
                let r = reproduce(robot, &model, t, &v, &Tamper::default())?;
                successes += usize::from(r.outcome == Outcome::Success);
            }
            Ok(CurvePoint {
                n,
                successes,
                runs: p.reproductions,
            })
        })
        .collect()
}

/// Random orderings of `0..len`.
pub fn orderings(len: usize, count: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let mut o: Vec<usize> = (0..len).collect();
            o.shuffle(&mut rng);
            o
        })
        .collect()
}

/// Demonstrations by the people of [`crate::people::PEOPLE`]: `per_person` each, pushes of
/// `push_distance`; (person, retargeted path).
pub fn people_demonstrations(
    robot: &RobotModel,
    t: Task,
    per_person: usize,
    push_distance: f64,
    seed: u64,
) -> Vec<(usize, JointTrajectory)> {
    let sensor = lfd::skeleton::SensorToRobot::default();
    let jobs: Vec<(usize, usize)> = (0..crate::people::PEOPLE.len())
        .flat_map(|w| (0..per_person).map(move |i| (w, i)))
        .collect();
    jobs.par_iter()
        .map(|&(w, i)| {
            let s = lfd::synth::demo_seed(seed, w, i);
            let (d, _) =
                crate::people::demonstrate(robot, t, push_distance, &crate::people::PEOPLE[w], s);
            (w, lfd::retarget::retarget(&d, &sensor, robot))
        })
        .collect()
}

/// Summary statistics: (mean, sample sd, min, max).
pub fn stats(x: &[f64]) -> (f64, f64, f64, f64) {
    let n = x.len() as f64;
    if x.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
    }
    let mean = x.iter().sum::<f64>() / n;
    let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    let min = x.iter().copied().fold(f64::INFINITY, f64::min);
    let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (mean, sd, min, max)
}

/// Median of values (None counted as larger than any number; None if more than half are None).
pub fn median_needed(v: &[Option<usize>]) -> Option<usize> {
    let mut s: Vec<usize> = v.iter().map(|x| x.unwrap_or(usize::MAX)).collect();
    s.sort_unstable();
    s.get(s.len().saturating_sub(1) / 2)
        .copied()
        .filter(|&x| x != usize::MAX)
}

/// Worst (largest) of values (None if any is None).
pub fn worst_needed(v: &[Option<usize>]) -> Option<usize> {
    v.iter().try_fold(0, |m, x| x.map(|x| m.max(x)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_known_values() {
        // 20 of 20: (0.839, 1); 10 of 20: (0.299, 0.701)
        let (lo, hi) = wilson(20, 20);
        assert!((lo - 0.8389).abs() < 1e-3 && hi == 1.0, "{lo} {hi}");
        let (lo, hi) = wilson(10, 20);
        assert!((lo - 0.2993).abs() < 1e-3 && (hi - 0.7007).abs() < 1e-3);
    }

    #[test]
    fn needed_is_the_start_of_the_last_run_at_or_above_095() {
        let c = |v: &[usize]| -> Vec<CurvePoint> {
            v.iter()
                .enumerate()
                .map(|(i, &s)| CurvePoint {
                    n: i + 1,
                    successes: s,
                    runs: 20,
                })
                .collect()
        };
        assert_eq!(needed(&c(&[20, 10, 19, 20, 19])), Some(3));
        assert_eq!(needed(&c(&[20, 20, 20])), Some(1));
        assert_eq!(needed(&c(&[20, 20, 18])), None);
        assert_eq!(median_needed(&[Some(3), None, Some(5)]), Some(5));
        assert_eq!(median_needed(&[None, None, Some(5)]), None);
        assert_eq!(worst_needed(&[Some(3), Some(7)]), Some(7));
        assert_eq!(worst_needed(&[Some(3), None]), None);
    }
}
