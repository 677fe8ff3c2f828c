//! Cost per control cycle and of training, measured with criterion. `scripts/bench` turns the
//! results into BENCHMARKS.md.
//!
//! Groups: `gmr/<f32|f64>/O<o>/K<k>` (one evaluation with covariances; f32 = firmware-core's fixed-size
//! path, f64 = lfd's reference), `gmr_trained/<mean|covariance>/<k>` (on EM-trained models),
//! `bits/<table|serial reference>`, `limiter`, `frame/{encode,decode,e2e_check}`, `step/{controller,drive}`,
//! `em/K<k>`.

use can_protocol::e2e::Checker;
use can_protocol::message::Position;
use can_protocol::{Message, NodeIds};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use firmware_core::limits::{Limiter, TABLE_I};
use firmware_core::loopback::{Loopback, Released};
use firmware_core::{Config, Controller, Gmr, MAX_COMPONENTS};
use host_sim::drive::{Drive, DriveConfig};
use lfd::gmm::{Data, EmConfig, Gmm};
use nalgebra::{DMatrix, DVector, SVector};
use std::hint::black_box;

/// A K-component model with D = 1 + O, well conditioned, time over 0..1.
fn model_params(k: usize, o: usize) -> Gmm {
    let d = 1 + o;
    Gmm {
        weights: vec![1.0 / k as f64; k],
        means: (0..k)
            .map(|i| {
                DVector::from_fn(d, |r, _| {
                    if r == 0 {
                        (i as f64 + 0.5) / k as f64
                    } else {
                        0.1 * r as f64 + 0.01 * i as f64
                    }
                })
            })
            .collect(),
        covs: (0..k)
            .map(|_| {
                DMatrix::from_fn(d, d, |r, c| {
                    if r == c {
                        0.02
                    } else if r == 0 || c == 0 {
                        0.004
                    } else {
                        0.001
                    }
                })
            })
            .collect(),
    }
}

fn blob(g: &Gmm) -> Vec<u8> {
    lfd::gmr::export(g, 0.0, 1.0).expect("export")
}

fn gmr(c: &mut Criterion) {
    let mut group = c.benchmark_group("gmr");
    macro_rules! f32_case {
        ($k:literal, $o:literal) => {{
            // the controller's GMR (capacity MAX_COMPONENTS) holding a K-component model
            let g = Gmr::<MAX_COMPONENTS, 1, $o>::from_bytes(&blob(&model_params($k, $o)))
                .expect("load");
            let mut t = 0.0f32;
            group.bench_function(BenchmarkId::new(format!("f32/O{}", $o), $k), |b| {
                b.iter(|| {
                    t = if t > 1.0 { 0.0 } else { t + 0.001 };
                    black_box(g.eval_with_covariance(&SVector::<f32, 1>::new(black_box(t))))
                })
            });
        }};
    }
    macro_rules! f64_case {
        ($k:literal, $o:literal) => {{
            let g = model_params($k, $o);
            let mut t = 0.0f64;
            group.bench_function(BenchmarkId::new(format!("f64/O{}", $o), $k), |b| {
                b.iter(|| {
                    t = if t > 1.0 { 0.0 } else { t + 0.001 };
                    black_box(lfd::gmr::regress(&g, 1, &[black_box(t)]))
                })
            });
        }};
    }
    macro_rules! both {
        ($($k:literal),*) => {$( f32_case!($k, 3); f32_case!($k, 6); f64_case!($k, 3); f64_case!($k, 6); )*};
    }
    both!(1, 2, 4, 8, 12);
    group.finish();
}

/// 6 synthetic reach demonstrations (2 per demonstrator), retargeted, 400 points each, D = 4; and
/// their time span, s. What the trained-model GMR and the EM benchmarks learn from.
fn reach_data() -> (Data, f64) {
    let robot = smart5_urdf::RobotModel::smart5();
    let demos: Vec<_> = lfd::synth::demonstrations(
        &robot,
        lfd::task::Task::Reach(lfd::task::ReachTarget::RightBottom),
        2,
        1,
    )
    .into_iter()
    .map(|(_, d)| lfd::retarget::retarget(&d, &lfd::skeleton::SensorToRobot::default(), &robot))
    .collect();
    lfd::train::dataset(&demos, 400)
}

/// GMR on models EM trained (K = 1..=12 fixed, on 6 synthetic reach demonstrations x 400 points): a
/// trained model's components rarely overlap, so most of their weights underflow at any time — which
/// the idealised models above never show. One evaluation, mean only and with covariances, the time
/// swept over the model's span.
fn gmr_trained(c: &mut Criterion) {
    let (data, span) = reach_data();
    let mut group = c.benchmark_group("gmr_trained");
    for k in 1..=MAX_COMPONENTS {
        let fit = lfd::gmm::fit(&data, k, &EmConfig::default()).expect("EM");
        let g = Gmr::<MAX_COMPONENTS, 1, 3>::from_bytes(
            &lfd::gmr::export(&fit.gmm, 0.0, span).expect("export"),
        )
        .expect("load");
        let step = span as f32 / 997.0;
        let mut t = 0.0f32;
        group.bench_function(BenchmarkId::new("mean", k), |b| {
            b.iter(|| {
                t = if t > span as f32 { 0.0 } else { t + step };
                black_box(g.eval(&SVector::<f32, 1>::new(black_box(t))))
            })
        });
        group.bench_function(BenchmarkId::new("covariance", k), |b| {
            b.iter(|| {
                t = if t > span as f32 { 0.0 } else { t + step };
                black_box(g.eval_with_covariance(&SVector::<f32, 1>::new(black_box(t))))
            })
        });
    }
    group.finish();
}

/// Bits on the wire of a frame: the byte tables against the serial reference.
fn bits(c: &mut Criterion) {
    let ids = NodeIds::default();
    let frames: Vec<_> = Message::setpoints(&[Position::from_rad(0.3).expect("p"); 6], &[0; 6])
        .iter()
        .map(|m| m.encode(&ids, 3))
        .collect();
    let mut i = 0usize;
    c.bench_function("bits/table (one 8-byte frame)", |b| {
        b.iter(|| {
            i = (i + 1) % frames.len();
            black_box(can_protocol::budget::classic_exact_bits(black_box(
                &frames[i],
            )))
        })
    });
    c.bench_function("bits/serial reference (one 8-byte frame)", |b| {
        b.iter(|| {
            i = (i + 1) % frames.len();
            black_box(can_protocol::budget::classic_exact_bits_reference(
                black_box(&frames[i]),
            ))
        })
    });
}

fn limiter(c: &mut Criterion) {
    let mut l = Limiter::new(TABLE_I, [0.0; 6]).expect("start");
    let mut i = 0u32;
    c.bench_function("limiter/step", |b| {
        b.iter(|| {
            i = i.wrapping_add(1);
            let x = (i % 2000) as f32 * 1e-3;
            black_box(l.step(black_box(&[x, -x, -0.5, x, 0.3, -x]), 0.001))
        })
    });
}

fn frames(c: &mut Criterion) {
    let ids = NodeIds::default();
    let m = Message::Setpoint {
        group: can_protocol::Group::B,
        q: [
            Position::from_raw(12345).expect("p"),
            Position::from_raw(-54321).expect("p"),
        ],
        limited: [0, 2],
    };
    let f = m.encode(&ids, 3);
    c.bench_function("frame/encode", |b| {
        b.iter(|| black_box(black_box(m).encode(&ids, 3)))
    });
    c.bench_function("frame/decode", |b| {
        b.iter(|| black_box(Message::decode(&ids, black_box(&f))))
    });
    let mut ck = Checker::new(2, Some(3000));
    let frames: Vec<_> = (0..15u8).map(|c| m.encode(&ids, c)).collect();
    let mut i = 0usize;
    let mut now = 0u64;
    c.bench_function("frame/e2e_check", |b| {
        b.iter(|| {
            i = (i + 1) % 15;
            now += 1000;
            black_box(ck.check(frames[i].id, frames[i].payload(), Some(now)))
        })
    });
}

fn steps(c: &mut Criterion) {
    let mut buf = [0u8; firmware_core::selftest::MODEL_LEN];
    let n = firmware_core::selftest::fixed_model(&mut buf).expect("model");
    let g = Gmr::<MAX_COMPONENTS, 1, 3>::from_bytes(&buf[..n]).expect("load");
    let cfg = Config::<3>::new(1e6); // a long trajectory: every measured step is a running one
    let q0 = cfg
        .hold
        .map(|q| Position::from_rad(f64::from(q)).unwrap_or_default());
    let mut bus = Loopback::new(cfg.ids, q0);
    let mut ctl = Controller::new(g, cfg).expect("config");
    let mut pin = Released;
    for _ in 0..100 {
        ctl.step(&mut bus, &mut pin);
    }
    c.bench_function("step/controller (K=4, loopback bus)", |b| {
        b.iter(|| black_box(ctl.step(&mut bus, &mut pin)))
    });

    let mut d = Drive::new(DriveConfig::default());
    let ids = NodeIds::default();
    for (counter, cmd) in [
        can_protocol::Command::Shutdown,
        can_protocol::Command::SwitchOn,
        can_protocol::Command::EnableOperation,
    ]
    .into_iter()
    .enumerate()
    {
        d.on_frame(&Message::Command(cmd).encode(&ids, counter as u8));
        d.advance();
    }
    let q = d
        .position()
        .map(|v| Position::from_rad(v).unwrap_or_default());
    let mut k = 0u8;
    c.bench_function("step/drive (3 setpoint frames in, one period)", |b| {
        b.iter(|| {
            k = (k + 1) % 15;
            for m in Message::setpoints(&q, &[0; 6]) {
                d.on_frame(&m.encode(&ids, k));
            }
            black_box(d.advance())
        })
    });
}

fn em(c: &mut Criterion) {
    let (data, _): (Data, f64) = reach_data();
    let mut group = c.benchmark_group("em");
    group.sample_size(10);
    for k in [1usize, 4, 8] {
        group.bench_function(
            BenchmarkId::from_parameter(format!("K{k} (6 x 400 x 4)")),
            |b| {
                b.iter(|| {
                    black_box(lfd::gmm::fit(
                        &data,
                        k,
                        &EmConfig {
                            max_iter: 100,
                            ..Default::default()
                        },
                    ))
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, gmr, gmr_trained, bits, limiter, frames, steps, em);
criterion_main!(benches);
