//! One step of the experiments' world: the quasi-static pusher-slider (`smart5_experiments::world`,
//! what the experiments run in today) beside the rigid-body engine (`smart5-physics`: the arm's
//! seven links, the tool, the boxes), on the reach scene (three stacks of three boxes, nine in all)
//! with the tool pushing into the centre stack's top.
//!
//! `cargo bench -p smart5-bench --bench world`

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Vector2, Vector3};
use smart5_experiments::quasi_static::{Block, World};
use smart5_physics::{BoxSpec, Materials, Scene, Tool};
use smart5_urdf::RobotModel;
use std::hint::black_box;

const DT: f64 = 0.001;
const BOX: f64 = 0.20;
const STACK_X: f64 = 1.00;
const STACK_Y: [f64; 3] = [0.22, 0.0, -0.22];
/// The tool forward, the wrist behind the flange (docs/experiments.md, the engine's world).
const WRIST: [f64; 3] = [0.0, -std::f64::consts::FRAC_PI_2, 0.0];

/// Axes for the flange at `target`, the wrist forward.
fn ik(robot: &RobotModel, target: Vector3<f64>) -> [f64; 6] {
    robot
        .flange_ik(&target, [0.0, 0.4, -2.4, WRIST[0], WRIST[1], WRIST[2]])
        .expect("in reach")
}

fn world_step(c: &mut Criterion) {
    let mut group =
        c.benchmark_group("world step (reach scene: 9 boxes, the tool pushing the top)");
    // the quasi-static world: the tool is a point that moves the plate
    let mut blocks = Vec::new();
    for y in STACK_Y {
        for l in 0..3 {
            let on = (l > 0).then(|| blocks.len() - 1);
            let c = Vector2::new(STACK_X + BOX / 2.0, y);
            blocks.push(Block::new(BOX, 1.0, c, 0.0, BOX * f64::from(l), on));
        }
    }
    let mut w = World::new(blocks, None, 0.4, 0.5);
    let mut x = STACK_X - 0.02;
    group.bench_function("quasi-static pusher-slider", |b| {
        b.iter(|| {
            x = if x > STACK_X + 0.2 {
                STACK_X - 0.02
            } else {
                x + 1e-4
            };
            black_box(w.step(Vector3::new(x, 0.0, 0.5), DT))
        })
    });
    // the engine: the same boxes, the arm posed at the same flange positions
    let robot = RobotModel::smart5();
    let poses: Vec<[f64; 6]> = (0..200)
        .map(|i| {
            ik(
                &robot,
                Vector3::new(STACK_X - 0.02 + 1e-3 * f64::from(i), 0.0, 0.5),
            )
        })
        .collect();
    let mut s = Scene::new(poses[0], DT, Tool::default(), Materials::default()).expect("scene");
    for y in STACK_Y {
        for l in 0..3 {
            let centre = [STACK_X + BOX / 2.0, y, BOX / 2.0 + BOX * f64::from(l)];
            s.add_box(BoxSpec {
                size: BOX,
                mass: 1.0,
                centre,
                yaw: 0.0,
            })
            .expect("box");
        }
    }
    let mut i = 0;
    group.bench_function("rapier3d: arm, tool, boxes", |b| {
        b.iter(|| {
            i = (i + 1) % poses.len();
            s.step(poses[i]);
        })
    });
    group.finish();
}

criterion_group!(benches, world_step);
criterion_main!(benches);
