//! 1 ms steps of the experiments' world: the rigid-body engine (`smart5-physics`: the arm's
//! links from the URDF, the tool, nine boxes) as the reach experiment builds and settles it
//! (`smart5_experiments::scene`, the arm at rest), the tool point then pushing 20 cm into the
//! centre stack's top box,
//! beside the quasi-static pusher-slider (`smart5_experiments::quasi_static`, what the experiments
//! ran in before the engine; now the engine's oracle) stepping the same push. Also the engine with
//! rapier's default solver settings, the peer of the experiments' (`smart5_physics::Solver`). Each iteration is one
//! whole push of [`STEPS`] steps from a freshly built world (built outside the timing), so every
//! step is a step of the push, with the drive's load read when the arm touches a box as the
//! experiments read it: the time per step is the iteration's over [`STEPS`].
//!
//! `cargo bench -p smart5-bench --bench world`

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use lfd::task::{self, BOX, IK_START, ReachTarget, STACK_X, STACK_Y, Task};
use nalgebra::{Vector2, Vector3};
use smart5_experiments::quasi_static::{Block, World};
use smart5_experiments::{Tamper, Variation};
use smart5_physics::Solver;
use smart5_urdf::RobotModel;
use std::hint::black_box;

const DT: f64 = 0.001;
/// Tool-point positions along the push, one per step (0.1 mm apart: 0.1 m/s).
const STEPS: usize = 2000;

fn world_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("world step");
    // the tool point's path: from 2 cm before the centre-top box's face 20 cm into it
    let face = ReachTarget::CentreTop.point();
    let along = |i: usize| face + Vector3::new(-0.02 + 0.2 * i as f64 / STEPS as f64, 0.0, 0.0);
    // the quasi-static world: the same nine boxes, the tool a point that moves the plate
    let mut blocks = Vec::new();
    for y in STACK_Y {
        for l in 0..3 {
            let on = (l > 0).then(|| blocks.len() - 1);
            let c = Vector2::new(STACK_X + BOX / 2.0, y);
            blocks.push(Block::new(BOX, 1.0, c, 0.0, BOX * f64::from(l), on));
        }
    }
    group.sample_size(10);
    group.bench_function("quasi-static pusher-slider, 9 boxes", |b| {
        b.iter_batched_ref(
            || World::new(blocks.clone(), None, 0.4, 0.5),
            |w| {
                for i in 0..STEPS {
                    black_box(w.step(along(i), DT));
                }
            },
            BatchSize::PerIteration,
        )
    });
    // the engine: the arm posed along the same path by the tasks' inverse kinematics
    let robot = RobotModel::smart5();
    let mut q = IK_START;
    let poses: Vec<[f64; 6]> = (0..STEPS)
        .map(|i| {
            q = task::inverse_kinematics(&robot, &along(i), q).expect("the path is in reach");
            task::with_wrist(q)
        })
        .collect();
    let t = Task::Reach(ReachTarget::CentreTop);
    let v = Variation::nominal();
    for (name, solver) in [
        (
            "rapier3d, arm and tool, 9 boxes (the experiments' solver)",
            Solver::default(),
        ),
        (
            "rapier3d, arm and tool, 9 boxes (rapier's default solver)",
            Solver::RAPIER,
        ),
    ] {
        // built and settled with the arm at rest, far from the boxes, as a reproduction starts
        // (settled with the tool beside the stack, the boxes were put to sleep in an island the
        // arm kept awake, and the stack fell through the floor: until 2026-12-25 these rows timed
        // that), then the arm moved to the push's start
        let build = || {
            let rest = task::with_wrist(lfd::synth::REST);
            let mut s = smart5_experiments::scene(t, &v, &Tamper::default(), rest, DT, solver)
                .expect("the reach scene")
                .0;
            s.step(poses[0]);
            s
        };
        // the push the rows time, once untimed: it must push the top box and keep the rest up
        let mut s = build();
        let top = |s: &smart5_physics::Scene| s.box_pose(5).expect("the centre stack's top box");
        let x0 = top(&s).centre[0];
        for q in &poses {
            s.step(*q);
        }
        let pushed = top(&s).centre[0] - x0;
        assert!(pushed > 0.1, "{name}: the top box moved {pushed} m");
        for i in 0..s.box_count() {
            let z = s.box_pose(i).expect("a box").centre[2];
            assert!(z > 0.09, "{name}: box {i} sank to z = {z} m");
        }
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                build,
                |s| {
                    for q in &poses {
                        s.step(*q);
                        if s.arm_touching() {
                            black_box(s.load_torques(*q));
                        }
                    }
                },
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, world_step);
criterion_main!(benches);
