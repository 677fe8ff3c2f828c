//! `smart5 world TASK --out DIR`: one reproduction of an experiment's task in the rigid-body
//! engine, written out so it can be looked at: the boxes' poses and the arm's axes every 10 ms,
//! every pair of parts that touched and when, a top-down and a side view, and a frame sequence.

use crate::fail::{Fail, Result};
use crate::plot::{self, Panel, Series};
use crate::term::{note, say, say_raw};
use lfd::task::{self, ReachTarget, Task, push};
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use smart5_experiments::{self as experiment, BoxPose, Part, Scene, Solver, Tamper, Variation};
use smart5_urdf::RobotModel;
use std::fmt::Write as _;
use std::path::PathBuf;

/// `smart5 world`.
#[derive(clap::Args)]
pub struct WorldArgs {
    /// The task: push, centre-top, right-bottom or left-middle (a reach target).
    task: String,
    /// Model file (`smart5 train`) to play; default: one learned from the synthetic people's
    /// demonstrations of the task (15 per person, `--seed`), as `smart5 experiment` learns it.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Seed of the synthetic people the default model is learned from.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Vary the world as a randomised reproduction does (box poses, support friction, encoder
    /// noise and counts, start pose), drawn from this seed; default: the nominal world.
    #[arg(long)]
    vary: Option<u64>,
    /// Side views in the frame sequence (frames.png), 2..=12.
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u8).range(2..=12))]
    frames: u8,
    /// Output folder (created; an existing one is replaced only if smart5 wrote it and --force
    /// is given): scene.csv, contacts.csv, topdown, side and frames (PNG and SVG).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    force: super::ForceArg,
}

/// The world every 10 ms.
struct Snapshot {
    t: f64,
    q: [f64; 6],
    /// The tool point, m.
    tool: Vector3<f64>,
    touching: bool,
    boxes: Vec<BoxPose>,
}

/// Every 10th step (the control period is 1 ms).
const EVERY: u64 = 10;

fn task_of(name: &str) -> Result<Task> {
    if name == "push" {
        return Ok(Task::Push);
    }
    ReachTarget::ALL
        .into_iter()
        .find(|r| r.name() == name)
        .map(Task::Reach)
        .ok_or_else(|| {
            Fail::usage(format!(
                "task {name}: not one of push, centre-top, right-bottom, left-middle"
            ))
        })
}

/// A part's name: the link's URDF name, the tool, the box by stack and level, the support.
fn part_name(p: Part, t: Task, links: &[&str]) -> String {
    match p {
        Part::Link(i) => links.get(i).map_or("a link".into(), |n| n.to_string()),
        Part::Tool => "tool".into(),
        Part::Box(_) if t == Task::Push => "push box".into(),
        Part::Box(i) => {
            let stack = ["left", "centre", "right"].get(i / 3).unwrap_or(&"?");
            let level = ["bottom", "middle", "top"].get(i % 3).unwrap_or(&"?");
            format!("box {stack}-{level}")
        }
        Part::Support => {
            if t == Task::Push {
                "table or floor".into()
            } else {
                "floor".into()
            }
        }
    }
}

/// `smart5 world`.
pub fn world_cmd(a: WorldArgs) -> Result {
    let t = task_of(&a.task)?;
    let inputs: Vec<PathBuf> = a.model.iter().cloned().collect();
    let mut outs = crate::out::Outputs::new(&inputs, a.force.force);
    let dir = outs.folder(&a.out, "world")?;
    let robot = RobotModel::smart5();
    let model = match &a.model {
        Some(p) => {
            super::model::ModelArgs {
                model: Some(p.clone()),
            }
            .load()?
            .bytes
        }
        None => {
            note!(
                "learning the model from the synthetic people's demonstrations (seed {})",
                a.seed
            );
            let demos = experiment::people_demonstrations(&robot, t, 15, push::DISTANCE, a.seed);
            let paths: Vec<_> = demos.into_iter().map(|(_, j)| j).collect();
            experiment::learn(&paths, &experiment::paper_training())
                .map_err(|e| Fail::system(e.to_string()))?
                .0
        }
    };
    let v = match a.vary {
        Some(s) => Variation::draw(&mut rand::rngs::StdRng::seed_from_u64(s)),
        None => Variation::nominal(),
    };
    let mut snaps = Vec::new();
    let mut first_touch: Vec<f64> = Vec::new();
    let mut links: Vec<String> = Vec::new();
    let run = experiment::reproduce_observed(
        &robot,
        &model,
        t,
        &v,
        &Tamper::default(),
        Solver::default(),
        &mut |s: &Scene, q| {
            let time = s.steps as f64 * s.dt();
            first_touch.resize(s.touched().len(), time);
            if links.is_empty() {
                links = s.link_names().iter().map(|n| n.to_string()).collect();
            }
            if s.steps.is_multiple_of(EVERY) {
                snaps.push(Snapshot {
                    t: time,
                    q,
                    tool: task::tool_point_at(s.robot(), &q),
                    touching: s.arm_touching(),
                    boxes: (0..s.box_count()).filter_map(|i| s.box_pose(i)).collect(),
                });
            }
        },
    )
    .map_err(|e| match e {
        experiment::ExperimentError::Export(_) | experiment::ExperimentError::Controller(_) => {
            Fail::input(format!("the model: {e}"))
        }
        e => Fail::system(e.to_string()),
    })?;
    let links: Vec<&str> = links.iter().map(String::as_str).collect();
    let write = |name: &str, text: String| {
        std::fs::write(dir.join(name), text)
            .map_err(|e| Fail::system(format!("cannot write {}: {e}", dir.join(name).display())))
    };
    write("scene.csv", scene_csv(&snaps))?;
    let mut contacts = String::from("first_s,part_a,part_b\n");
    for (&(p, q), s) in run.touched.iter().zip(&first_touch) {
        let (p, q) = (part_name(p, t, &links), part_name(q, t, &links));
        let _ = writeln!(contacts, "{s:.3},{p},{q}");
    }
    write("contacts.csv", contacts)?;
    figures(&robot, t, &run, &snaps, usize::from(a.frames), &dir)?;
    outs.commit()?;
    say_raw!("{}: {}\n", experiment::task_name(t), run.outcome.name());
    for (i, b) in run.boxes.iter().enumerate() {
        let d = b.displacement();
        say_raw!(
            "  {}: moved {:.1} cm (x {:+.1}, y {:+.1}), turned {:.1} deg, tilted {:.1} deg\n",
            part_name(Part::Box(i), t, &links),
            d.norm() * 100.0,
            d.x * 100.0,
            d.y * 100.0,
            b.turned().to_degrees(),
            b.end.tilt().to_degrees()
        );
    }
    say!(
        "{} pairs of parts touched; the arm touched a box in {} of its steps",
        run.touched.len(),
        run.contact_steps
    );
    say!("written: {}", a.out.display());
    Ok(())
}

/// The snapshots as CSV: time, axes, tool point, whether the arm touches a box, each box's centre
/// and orientation (x, y, z, w).
fn scene_csv(snaps: &[Snapshot]) -> String {
    let mut s = String::from(
        "t_s,q1_rad,q2_rad,q3_rad,q4_rad,q5_rad,q6_rad,tool_x_m,tool_y_m,tool_z_m,arm_touching",
    );
    let boxes = snaps.first().map_or(0, |f| f.boxes.len());
    for i in 0..boxes {
        for c in ["x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"] {
            let _ = write!(s, ",box{i}_{c}");
        }
    }
    s.push('\n');
    for f in snaps {
        let _ = write!(s, "{:.3}", f.t);
        for v in f.q.iter().chain(f.tool.iter()) {
            let _ = write!(s, ",{v:.6}");
        }
        let _ = write!(s, ",{}", u8::from(f.touching));
        for b in &f.boxes {
            for v in b.centre.iter().chain(&b.rotation) {
                let _ = write!(s, ",{v:.6}");
            }
        }
        s.push('\n');
    }
    s
}

/// A box's outline seen from the side (its corners' convex hull in X-Z), closed.
fn side_outline(size: f64, p: &BoxPose) -> Series {
    let [x, y, z, w] = p.rotation;
    let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
    let c = Vector3::from(p.centre);
    let h = size / 2.0;
    let mut pts: Vec<(f64, f64)> = (0..8)
        .map(|k| {
            let s = |b: usize| if k & b == 0 { -h } else { h };
            let q = c + r * Vector3::new(s(1), s(2), s(4));
            (q.x, q.z)
        })
        .collect();
    let mut hull = convex_hull(&mut pts);
    if let Some(&first) = hull.first() {
        hull.push(first);
    }
    hull
}

/// The convex hull of `pts` (Andrew's monotone chain), counter-clockwise.
fn convex_hull(pts: &mut [(f64, f64)]) -> Vec<(f64, f64)> {
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// The arm as a line through its joints' origins, the flange and the tool point, from the side.
fn arm_side(robot: &RobotModel, q: &[f64; 6]) -> Series {
    let mut frames = Vec::new();
    let mut line = vec![(0.0, 0.0)];
    if let Ok(chain) = robot.flange_chain()
        && chain.frames(q, &mut frames).is_ok()
    {
        line.extend(frames.iter().map(|f| {
            let p = f.link.translation.vector;
            (p.x, p.z)
        }));
    }
    let p = task::tool_point_at(robot, q);
    line.push((p.x, p.z));
    line
}

/// What stands under the boxes, from the side: the push table's slab.
fn support_side(t: Task) -> Vec<Series> {
    if t != Task::Push {
        return Vec::new();
    }
    let tb = experiment::PUSH_TABLE;
    vec![vec![
        (tb.min[0], 0.0),
        (tb.min[0], tb.z),
        (tb.max[0], tb.z),
        (tb.max[0], 0.0),
    ]]
}

fn figures(
    robot: &RobotModel,
    t: Task,
    run: &experiment::Run,
    snaps: &[Snapshot],
    frames: usize,
    dir: &std::path::Path,
) -> Result {
    let name = experiment::task_name(t);
    let tool: Vec<Vector3<f64>> = snaps.iter().map(|f| f.tool).collect();
    let flange: Vec<Vector3<f64>> = snaps
        .iter()
        .filter_map(|f| robot.flange(&f.q).ok().map(|p| p.translation.vector))
        .collect();
    // top-down
    let mut p = Panel::new(
        format!("{name}: {} (boxes at the start grey)", run.outcome.name()),
        "Y, m",
    );
    super::experiment::top_down_boxes(&mut p, &run.boxes);
    p.background_label = "boxes at the start".into();
    p.outlines_label = "boxes at the end".into();
    p.equal_aspect = true;
    p.lines.push((
        0,
        "tool point".into(),
        tool.iter().map(|v| (v.x, v.y)).collect(),
    ));
    p.lines.push((
        1,
        "flange".into(),
        flange.iter().map(|v| (v.x, v.y)).collect(),
    ));
    plot::write(
        &dir.join("topdown"),
        "Top-down (X forward, Y left)",
        &[p],
        "X, m",
    )?;
    // side view: the start and the end
    let side_panel = |title: String, at: Option<&Snapshot>, end: bool| {
        let mut p = Panel::new(title, "Z, m");
        p.equal_aspect = true;
        p.background = support_side(t);
        for b in &run.boxes {
            p.background.push(side_outline(b.size, &b.start));
        }
        p.background_label = if t == Task::Push {
            "the table, the box at the start".into()
        } else {
            "boxes at the start".into()
        };
        let boxes: Vec<(f64, BoxPose)> = match at {
            Some(s) => run
                .boxes
                .iter()
                .zip(&s.boxes)
                .map(|(b, pose)| (b.size, *pose))
                .collect(),
            None => run.boxes.iter().map(|b| (b.size, b.end)).collect(),
        };
        for (size, pose) in boxes {
            p.outlines.push(side_outline(size, &pose));
        }
        p.outlines_label = if end { "boxes at the end" } else { "boxes now" }.into();
        let until = at.map_or(tool.len(), |s| {
            snaps.iter().position(|x| x.t >= s.t).unwrap_or(0) + 1
        });
        p.lines.push((
            0,
            "tool point".into(),
            tool[..until.min(tool.len())]
                .iter()
                .map(|v| (v.x, v.z))
                .collect(),
        ));
        let q = at.or(snaps.last()).map(|s| s.q);
        if let Some(q) = q {
            p.lines.push((1, "arm".into(), arm_side(robot, &q)));
        }
        p
    };
    plot::write(
        &dir.join("side"),
        "Side view (X forward, Z up; projected on X-Z)",
        &[side_panel(
            format!("{name}: {} (the arm at the end)", run.outcome.name()),
            None,
            true,
        )],
        "X, m",
    )?;
    // the frame sequence, every panel to one scale
    let mut panels: Vec<Panel> = (0..frames)
        .filter_map(|k| {
            let i = k * snaps.len().saturating_sub(1) / (frames - 1).max(1);
            snaps
                .get(i)
                .map(|s| side_panel(format!("t = {:.2} s", s.t), Some(s), false))
        })
        .collect();
    let (mut xs, mut zs) = (
        (f64::INFINITY, f64::NEG_INFINITY),
        (f64::INFINITY, f64::NEG_INFINITY),
    );
    for p in &panels {
        let series = p.background.iter().chain(&p.outlines);
        for &(x, z) in series.chain(p.lines.iter().map(|(_, _, l)| l)).flatten() {
            xs = (xs.0.min(x), xs.1.max(x));
            zs = (zs.0.min(z), zs.1.max(z));
        }
    }
    if xs.0 <= xs.1 && zs.0 <= zs.1 {
        for p in &mut panels {
            p.x_range = Some(xs);
            p.y_range = Some(zs);
        }
    }
    plot::write(
        &dir.join("frames"),
        &format!("{name}: the run from the side"),
        &panels,
        "X, m",
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn extent(s: &Series) -> (f64, f64, f64, f64) {
        s.iter().fold(
            (
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ),
            |(a, b, c, d), &(x, z)| (a.min(x), b.max(x), c.min(z), d.max(z)),
        )
    }

    #[test]
    fn a_box_from_the_side_is_its_corners_hull() {
        let standing = BoxPose {
            centre: [1.0, 0.0, 0.1],
            rotation: [0.0, 0.0, 0.0, 1.0],
        };
        let s = side_outline(0.2, &standing);
        // a closed rectangle: four corners and the first again
        assert_eq!(s.len(), 5, "{s:?}");
        assert_eq!(s.first(), s.last());
        let (x0, x1, z0, z1) = extent(&s);
        assert!((x0 - 0.9).abs() < 1e-12 && (x1 - 1.1).abs() < 1e-12);
        assert!(z0.abs() < 1e-12 && (z1 - 0.2).abs() < 1e-12);
        // tipped 45 degrees about Y: a diamond as wide and tall as the diagonal
        let h = std::f64::consts::FRAC_PI_8;
        let tipped = BoxPose {
            rotation: [0.0, h.sin(), 0.0, h.cos()],
            ..standing
        };
        let s = side_outline(0.2, &tipped);
        assert_eq!(s.len(), 5, "{s:?}");
        let (x0, x1, z0, z1) = extent(&s);
        let d = 0.1 * std::f64::consts::SQRT_2;
        assert!((x1 - x0 - 2.0 * d).abs() < 1e-9 && (z1 - z0 - 2.0 * d).abs() < 1e-9);
    }
}
