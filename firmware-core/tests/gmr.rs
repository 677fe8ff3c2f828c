//! The f32 GMR against an independent f64 reference (nalgebra dynamic matrices, the textbook
//! formulas), against analytic one-component cases, and model loading against bad bytes.

use firmware_core::Gmr;
use firmware_core::model::{self, Header, ModelError};
use nalgebra::{DMatrix, DVector, SVector};
use proptest::prelude::*;
use rand::{Rng, SeedableRng, rngs::StdRng};

struct Params {
    priors: Vec<f64>,
    means: Vec<DVector<f64>>,
    covs: Vec<DMatrix<f64>>,
}

fn blob(p: &Params, i: u8, o: u8) -> Vec<u8> {
    let h = Header {
        magic: model::MAGIC,
        version: model::VERSION,
        k: p.priors.len() as u8,
        i,
        o,
        t0: 0.0,
        t1: 10.0,
    };
    let mut values = Vec::new();
    values.extend(p.priors.iter().map(|&v| v as f32));
    for (m, c) in p.means.iter().zip(&p.covs) {
        values.extend(m.iter().map(|&v| v as f32));
        for r in 0..c.nrows() {
            values.extend((0..c.ncols()).map(|col| c[(r, col)] as f32));
        }
    }
    let mut out = vec![0u8; model::encoded_len(&h)];
    let n = model::encode(&h, values, &mut out).expect("encode");
    out.truncate(n);
    out
}

fn random_params(rng: &mut StdRng, k: usize, d: usize) -> Params {
    let mut priors: Vec<f64> = (0..k).map(|_| rng.random_range(0.2..1.0)).collect();
    let s: f64 = priors.iter().sum();
    priors.iter_mut().for_each(|p| *p /= s);
    let means = (0..k)
        .map(|_| DVector::from_fn(d, |_, _| rng.random_range(-1.0..1.0)))
        .collect();
    let covs = (0..k)
        .map(|_| {
            let a = DMatrix::from_fn(d, d, |_, _| rng.random_range(-0.5..0.5));
            // well-conditioned SPD: A A^T + 0.1 I, stored as f32 exactly symmetric
            let c = &a * a.transpose() + DMatrix::identity(d, d) * 0.1;
            c.map(|v| v as f32 as f64)
        })
        .collect();
    Params {
        priors: priors.iter().map(|&p| p as f32 as f64).collect(),
        means,
        covs,
    }
}

/// The reference: textbook GMR in f64.
fn reference(p: &Params, x: &DVector<f64>, i: usize) -> (DVector<f64>, DMatrix<f64>, DMatrix<f64>) {
    let d = p.means[0].len();
    let o = d - i;
    let mut w = Vec::new();
    let mut means = Vec::new();
    let mut conds = Vec::new();
    for k in 0..p.priors.len() {
        let c = &p.covs[k];
        let sxx = c.view((0, 0), (i, i)).into_owned();
        let syx = c.view((i, 0), (o, i)).into_owned();
        let syy = c.view((i, i), (o, o)).into_owned();
        let inv = sxx.clone().try_inverse().expect("invertible");
        let dx = x - p.means[k].rows(0, i);
        let dens = (-0.5 * (dx.transpose() * &inv * &dx)[(0, 0)]).exp()
            / ((2.0 * std::f64::consts::PI).powi(i as i32) * sxx.determinant()).sqrt();
        w.push(p.priors[k] * dens);
        means.push(p.means[k].rows(i, o).into_owned() + &syx * &inv * &dx);
        conds.push(&syy - &syx * &inv * syx.transpose());
    }
    let total: f64 = w.iter().sum();
    let beta: Vec<f64> = w.iter().map(|v| v / total).collect();
    let mean = means
        .iter()
        .zip(&beta)
        .fold(DVector::zeros(o), |a, (m, b)| a + m * *b);
    let second = (0..beta.len()).fold(DMatrix::zeros(o, o), |a, k| {
        a + (&conds[k] + &means[k] * means[k].transpose()) * beta[k]
    });
    let exact = second - &mean * mean.transpose();
    let eq11 = (0..beta.len()).fold(DMatrix::zeros(o, o), |a, k| {
        a + &conds[k] * (beta[k] * beta[k])
    });
    (mean, exact, eq11)
}

fn rel_close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-4 * scale.max(1e-3)
}

fn check_against_reference<const K: usize, const I: usize, const O: usize>(seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let p = random_params(&mut rng, K, I + O);
    let g = Gmr::<K, I, O>::from_bytes(&blob(&p, I as u8, O as u8)).expect("load");
    for _ in 0..50 {
        let x = DVector::from_fn(I, |_, _| rng.random_range(-1.5..1.5));
        let (m, exact, eq11) = reference(&p, &x, I);
        let xs = SVector::<f32, I>::from_iterator(x.iter().map(|&v| v as f32));
        let (out, cov) = g.eval_with_covariance(&xs).expect("eval");
        assert!(out.in_distribution);
        let scale = m.amax().max(1.0);
        for r in 0..O {
            assert!(
                rel_close(f64::from(out.mean[r]), m[r], scale),
                "mean[{r}] {} vs {}",
                out.mean[r],
                m[r]
            );
            let cs = exact.amax();
            for c in 0..O {
                assert!(
                    rel_close(f64::from(cov.exact[(r, c)]), exact[(r, c)], cs),
                    "exact[{r},{c}] {} vs {}",
                    cov.exact[(r, c)],
                    exact[(r, c)]
                );
                assert!(
                    rel_close(f64::from(cov.eq11[(r, c)]), eq11[(r, c)], eq11.amax()),
                    "eq11[{r},{c}]"
                );
            }
        }
    }
}

#[test]
fn when_random_spd_models_expect_f32_agrees_with_f64_reference_to_1e_4() {
    for seed in 0..20 {
        check_against_reference::<1, 1, 3>(seed);
        check_against_reference::<4, 1, 3>(seed);
        check_against_reference::<8, 1, 6>(seed);
        check_against_reference::<3, 2, 2>(seed);
        check_against_reference::<12, 1, 3>(seed);
    }
}

#[test]
fn when_one_component_expect_linear_gaussian_conditioning() {
    // x ~ N(1, 4); y = [2, -1] + cov; Sigma_yx = [2, -1]^T
    // mean y|x = mu_y + Sigma_yx / 4 (x - 1); cov = Sigma_yy - Sigma_yx Sigma_xy / 4
    let c = DMatrix::from_row_slice(3, 3, &[4.0, 2.0, -1.0, 2.0, 3.0, 0.5, -1.0, 0.5, 2.0]);
    let p = Params {
        priors: vec![1.0],
        means: vec![DVector::from_vec(vec![1.0, 2.0, -1.0])],
        covs: vec![c],
    };
    let g = Gmr::<1, 1, 2>::from_bytes(&blob(&p, 1, 2)).expect("load");
    let (out, cov) = g
        .eval_with_covariance(&SVector::<f32, 1>::new(3.0))
        .expect("eval");
    assert!((out.mean[0] - (2.0 + 2.0 / 4.0 * 2.0)).abs() < 1e-6);
    assert!((out.mean[1] - (-1.0 - 1.0 / 4.0 * 2.0)).abs() < 1e-6);
    let want = [[3.0 - 1.0, 0.5 + 0.5], [0.5 + 0.5, 2.0 - 0.25]];
    for r in 0..2 {
        for col in 0..2 {
            assert!((cov.exact[(r, col)] - want[r][col]).abs() < 1e-6);
            assert!((cov.eq11[(r, col)] - want[r][col]).abs() < 1e-6); // beta = 1: Eq. 11 is exact
        }
    }
    // log density of N(3; 1, 4) = -0.5 log(2 pi 4) - 0.5 (2^2 / 4)
    let ld = -0.5 * (2.0 * std::f32::consts::PI * 4.0).ln() - 0.5;
    assert!((out.log_density - ld).abs() < 1e-5);
}

#[test]
fn when_query_far_from_every_component_expect_defined_result_and_flag() {
    let mut rng = StdRng::seed_from_u64(7);
    let p = random_params(&mut rng, 4, 4);
    let g = Gmr::<4, 1, 3>::from_bytes(&blob(&p, 1, 3)).expect("load");
    for x in [1e3f32, -1e6, 1e20, f32::MAX, -f32::MAX] {
        let (out, cov) = g
            .eval_with_covariance(&SVector::<f32, 1>::new(x))
            .expect("eval");
        assert!(!out.in_distribution, "x={x}");
        assert!(
            out.mean
                .iter()
                .chain(cov.exact.iter())
                .chain(cov.eq11.iter())
                .all(|v| v.is_finite()),
            "x={x}: {out:?}"
        );
        assert!((out.beta.iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }
    assert!(g.eval(&SVector::<f32, 1>::new(f32::NAN)).is_err());
}

#[test]
fn when_every_weight_underflows_expect_the_nearest_components_own_covariance() {
    // at x = 1e20 every |z|^2 overflows: the answer is the nearest component's (in f32 they are
    // all 1e20 away, so the first), and both covariances are its conditional covariance S_k
    let mut rng = StdRng::seed_from_u64(5);
    let p = random_params(&mut rng, 3, 4);
    let g = Gmr::<3, 1, 3>::from_bytes(&blob(&p, 1, 3)).expect("load");
    let (out, cov) = g
        .eval_with_covariance(&SVector::<f32, 1>::new(1e20))
        .expect("eval");
    assert!(!out.in_distribution);
    let j = out
        .beta
        .iter()
        .position(|b| *b == 1.0)
        .expect("one beta of 1");
    assert_eq!(out.beta.iter().sum::<f32>(), 1.0);
    let nearest = Params {
        priors: vec![1.0],
        means: vec![p.means[j].clone()],
        covs: vec![p.covs[j].clone()],
    };
    let (_, s, _) = reference(&nearest, &DVector::from_vec(vec![1.0]), 1);
    for r in 0..3 {
        for c in 0..3 {
            for (name, got) in [("exact", cov.exact[(r, c)]), ("eq11", cov.eq11[(r, c)])] {
                assert!(
                    rel_close(f64::from(got), s[(r, c)], s.amax()),
                    "{name}[{r},{c}] {got} vs {}",
                    s[(r, c)]
                );
            }
        }
    }
}

#[test]
fn when_k_component_model_in_larger_capacity_expect_bit_identical_results() {
    // K is read at run time: the unused storage of a capacity-12 GMR must not change one bit
    let mut rng = StdRng::seed_from_u64(11);
    for k in [1usize, 2, 5] {
        let bytes = blob(&random_params(&mut rng, k, 4), 1, 3);
        let exact = |x: f32| {
            macro_rules! at {
                ($n:literal) => {{
                    let g = Gmr::<$n, 1, 3>::from_bytes(&bytes).expect("load");
                    let (o, c) = g
                        .eval_with_covariance(&SVector::<f32, 1>::new(x))
                        .expect("eval");
                    (o.mean, o.log_density, o.beta[..k].to_vec(), c)
                }};
            }
            let small = match k {
                1 => at!(1),
                2 => at!(2),
                _ => at!(5),
            };
            (small, at!(12))
        };
        let g12 = Gmr::<12, 1, 3>::from_bytes(&bytes).expect("load");
        assert_eq!(g12.components(), k);
        for i in -20..=120 {
            let (small, big) = exact(i as f32 * 0.01);
            assert_eq!(small, big, "K={k} x={}", i as f32 * 0.01);
        }
        let o = g12.eval(&SVector::<f32, 1>::new(0.5)).expect("eval");
        assert!(
            o.beta[k..].iter().all(|b| *b == 0.0),
            "unused components get no weight"
        );
    }
}

#[test]
fn when_model_bytes_are_wrong_expect_typed_errors() {
    let mut rng = StdRng::seed_from_u64(3);
    let good = blob(&random_params(&mut rng, 2, 4), 1, 3);
    assert!(Gmr::<2, 1, 3>::from_bytes(&good).is_ok());
    assert!(matches!(
        Gmr::<1, 1, 3>::from_bytes(&good),
        Err(ModelError::Size {
            found: (2, 1, 3),
            capacity: 1,
            ..
        })
    ));
    assert!(matches!(
        Gmr::<12, 1, 2>::from_bytes(&good),
        Err(ModelError::Size {
            found: (2, 1, 3),
            dims: (1, 2),
            ..
        })
    ));
    let mut damaged = good.clone();
    damaged[20] ^= 1;
    assert!(matches!(
        Gmr::<2, 1, 3>::from_bytes(&damaged),
        Err(ModelError::Checksum { .. })
    ));
    assert!(matches!(
        Gmr::<2, 1, 3>::from_bytes(&good[..5]),
        Err(ModelError::TooShort { .. })
    ));

    let reblob = |f: &dyn Fn(&mut Params)| {
        let mut p = random_params(&mut StdRng::seed_from_u64(3), 2, 4);
        f(&mut p);
        Gmr::<2, 1, 3>::from_bytes(&blob(&p, 1, 3)).err()
    };
    assert!(matches!(
        reblob(&|p| p.priors[0] = 0.9),
        Some(ModelError::PriorSum { .. })
    ));
    assert!(matches!(
        reblob(&|p| p.means[1][2] = f64::NAN),
        Some(ModelError::NonFinite { .. })
    ));
    assert!(matches!(
        reblob(&|p| p.covs[1][(0, 2)] += 0.5),
        Some(ModelError::NotSymmetric { component: 1 })
    ));
    assert!(matches!(
        reblob(&|p| p.covs[0][(0, 0)] = -1.0),
        Some(ModelError::NotPositiveDefinite { component: 0 })
    ));
    // SPD input block, but the whole covariance is not (y perfectly determined and more)
    assert!(matches!(
        reblob(&|p| {
            p.covs[1] = DMatrix::from_row_slice(
                4,
                4,
                &[
                    1.0, 2.0, 0.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
                ],
            );
        }),
        Some(ModelError::NotPositiveDefinite { component: 1 })
    ));
    let mut bad_magic = good.clone();
    bad_magic[0] = b'X';
    let n = bad_magic.len();
    let crc = crc32(&bad_magic[..n - 4]);
    bad_magic[n - 4..].copy_from_slice(&crc.to_le_bytes());
    assert_eq!(
        Gmr::<2, 1, 3>::from_bytes(&bad_magic).err(),
        Some(ModelError::BadMagic)
    );
}

fn crc32(b: &[u8]) -> u32 {
    crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(b)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10_000))]

    #[test]
    fn random_bytes_never_panic_model_loading(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = Gmr::<2, 1, 3>::from_bytes(&bytes);
        let _ = model::parse(&bytes);
    }

    #[test]
    fn random_bytes_with_valid_checksum_never_panic(mut bytes in proptest::collection::vec(any::<u8>(), 8..400), head in any::<bool>()) {
        // get past the checksum (and often the magic), so the deeper checks see random content
        if head { bytes[..4].copy_from_slice(&model::MAGIC); }
        let n = bytes.len();
        let crc = crc32(&bytes[..n - 4]);
        bytes[n - 4..].copy_from_slice(&crc.to_le_bytes());
        let _ = Gmr::<2, 1, 3>::from_bytes(&bytes);
    }

    #[test]
    fn random_values_in_a_valid_frame_never_panic(values in proptest::collection::vec(any::<f32>(), 2 + 2 * (4 + 16))) {
        let h = Header { magic: model::MAGIC, version: 1, k: 2, i: 1, o: 3, t0: 0.0, t1: 1.0 };
        let mut out = vec![0u8; model::encoded_len(&h)];
        let n = model::encode(&h, values, &mut out).expect("encode");
        if let Ok(g) = Gmr::<2, 1, 3>::from_bytes(&out[..n]) {
            let _ = g.eval_with_covariance(&SVector::<f32, 1>::new(0.5));
        }
    }
}

#[test]
fn when_jacobian_asked_expect_it_to_match_central_differences_of_the_mean() {
    let mut rng = StdRng::seed_from_u64(21);
    for k in [1usize, 3, 6] {
        let bytes = blob(&random_params(&mut rng, k, 4), 1, 3);
        let g = Gmr::<12, 1, 3>::from_bytes(&bytes).expect("load");
        for i in 0..60 {
            let x = -0.5 + i as f32 * 0.03;
            let (out, jac) = g
                .eval_with_jacobian(&SVector::<f32, 1>::new(x))
                .expect("eval");
            assert_eq!(out, g.eval(&SVector::<f32, 1>::new(x)).expect("eval"));
            if !out.in_distribution {
                continue;
            }
            // central differences in f64 of the f32 mean: h = 1e-3 keeps rounding (~1e-7 / h) small
            let h = 1e-3f32;
            let at = |x: f32| g.eval(&SVector::<f32, 1>::new(x)).expect("eval").mean;
            let fd = (at(x + h) - at(x - h)) / (2.0 * h);
            for o in 0..3 {
                let scale = fd[o].abs().max(1.0);
                assert!(
                    (jac[(o, 0)] - fd[o]).abs() <= 2e-2 * scale,
                    "K={k} x={x} output {o}: jacobian {} vs differences {}",
                    jac[(o, 0)],
                    fd[o]
                );
            }
        }
    }
}

#[test]
fn when_components_come_in_any_order_expect_the_same_answers_and_betas_in_file_order() {
    // the GMR evaluates its components in order of their time mean: a file in another order must
    // give the same bits, with each responsibility reported against its own file component
    let mut rng = StdRng::seed_from_u64(31);
    for k in [3usize, 6, 9] {
        let p = random_params(&mut rng, k, 4);
        // reversed and rotated copies of the same mixture
        let perm: Vec<usize> = (0..k).rev().collect();
        let shuffled = Params {
            priors: perm.iter().map(|&j| p.priors[j]).collect(),
            means: perm.iter().map(|&j| p.means[j].clone()).collect(),
            covs: perm.iter().map(|&j| p.covs[j].clone()).collect(),
        };
        let a = Gmr::<12, 1, 3>::from_bytes(&blob(&p, 1, 3)).expect("load");
        let b = Gmr::<12, 1, 3>::from_bytes(&blob(&shuffled, 1, 3)).expect("load");
        for i in 0..50 {
            let x = SVector::<f32, 1>::new(-1.2 + i as f32 * 0.05);
            let (oa, ca) = a.eval_with_covariance(&x).expect("eval");
            let (ob, cb) = b.eval_with_covariance(&x).expect("eval");
            assert_eq!(
                (oa.mean, oa.log_density, ca),
                (ob.mean, ob.log_density, cb),
                "K={k} x={x}"
            );
            for (slot, &j) in perm.iter().enumerate() {
                assert_eq!(ob.beta[slot], oa.beta[j], "K={k} x={x}: component {j}");
            }
            // the responsibilities follow the components: the largest belongs to the nearest mean
            let nearest = (0..k)
                .min_by(|&i, &j| {
                    let d = |c: usize| (p.means[c][0] - f64::from(x[0])).abs();
                    d(i).total_cmp(&d(j))
                })
                .expect("k > 0");
            assert!(oa.beta[nearest] > 0.0, "K={k} x={x}");
        }
    }
}
