//! The negative controls: runs set up to fail in a known way, so that a judge that passes
//! everything is caught.

use crate::*;
use lfd::retarget::JointTrajectory;
use lfd::task::{ReachTarget, Task};
use smart5_urdf::RobotModel;

/// The negative controls of the experiment whose subtasks gave `rows` (the people's demonstrations,
/// `per_person` each, seed `seed`): runs that must fail, and how. Reach: the right-bottom model
/// with the right and centre stacks swapped after training, and with axis 1 turning the opposite
/// way (both: the wrong box). Push: a model learned from 35 cm pushes (the box not properly moved).
pub fn negative_controls(
    robot: &RobotModel,
    rows: &[SubtaskReport],
    cfg: &ExperimentConfig,
    per_person: usize,
    seed: u64,
) -> Result<Vec<Control>, ExperimentError> {
    let run = |model: &[u8], t: Task, n: usize, tamper: Tamper| {
        reproductions(robot, model, t, n, seed ^ 0x5EED, &tamper)
    };
    let mut out = Vec::new();
    if rows.iter().all(|r| r.task != Task::Push) {
        let t = Task::Reach(ReachTarget::RightBottom);
        if let Some(r) = rows.iter().find(|r| r.task == t) {
            out.push(Control {
                name: "reach right-bottom, the right and centre stacks swapped after training"
                    .into(),
                expect: Outcome::WrongBox,
                runs: run(
                    &r.model,
                    t,
                    cfg.reproductions,
                    Tamper {
                        swap_stacks: Some((1, 2)),
                        ..Tamper::default()
                    },
                )?,
            });
            out.push(Control {
                name: "reach right-bottom, axis 1 turning the opposite way".into(),
                expect: Outcome::WrongBox,
                runs: run(
                    &r.model,
                    t,
                    cfg.reproductions,
                    Tamper {
                        flip_axis1: true,
                        ..Tamper::default()
                    },
                )?,
            });
        }
    } else {
        let demos = people_demonstrations(robot, Task::Push, per_person, 0.35, seed ^ 35);
        let paths: Vec<JointTrajectory> = demos.into_iter().map(|(_, j)| j).collect();
        let (model, _) = learn(&paths, &cfg.train)?;
        out.push(Control {
            name: "push, the model learned from 35 cm pushes".into(),
            expect: Outcome::NotProperlyMoved,
            runs: run(&model, Task::Push, cfg.reproductions, Tamper::default())?,
        });
    }
    Ok(out)
}

/// Pool curves point by point: (n, successes, runs).
pub fn pooled(curves: &[&Vec<CurvePoint>]) -> Vec<(usize, usize, usize)> {
    let n = curves.iter().map(|c| c.len()).max().unwrap_or(0);
    (0..n)
        .map(|i| {
            let pts: Vec<&CurvePoint> = curves.iter().filter_map(|c| c.get(i)).collect();
            (
                pts.first().map_or(i + 1, |p| p.n),
                pts.iter().map(|p| p.successes).sum(),
                pts.iter().map(|p| p.runs).sum(),
            )
        })
        .collect()
}
