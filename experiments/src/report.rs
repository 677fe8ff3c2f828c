//! An experiment's subtasks run end to end, and their results as the Markdown tables of
//! docs/experiments.md.

use crate::*;
use lfd::retarget::JointTrajectory;
use lfd::task::Task;
use lfd::train::TrainConfig;
use rand::{SeedableRng, rngs::StdRng};
use rayon::prelude::*;
use smart5_urdf::RobotModel;

/// Settings of an experiment.
#[derive(Clone, Debug)]
pub struct ExperimentConfig {
    /// Randomised reproductions of the model learned from every demonstration.
    pub reproductions: usize,
    /// Random orderings per learning curve.
    pub orderings: usize,
    /// The protocol (n_max, reproductions per n, training of the curves' models, seed).
    pub protocol: Protocol,
    /// Training of the model learned from every demonstration.
    pub train: TrainConfig,
}

/// One subtask's results.
#[derive(Clone, Debug)]
pub struct SubtaskReport {
    /// The task.
    pub task: Task,
    /// Each demonstration: (person, what its own path did in the world).
    pub demos: Vec<(usize, Outcome)>,
    /// K chosen by BIC for the model learned from every demonstration.
    pub k: usize,
    /// That model's file.
    pub model: Vec<u8>,
    /// Its randomised reproductions.
    pub runs: Vec<Run>,
    /// Learning curves over the demonstrations of everyone, one per ordering.
    pub several: Vec<Vec<CurvePoint>>,
    /// Learning curves over one person's demonstrations: (person, curve), per person and ordering.
    pub single: Vec<(usize, Vec<CurvePoint>)>,
}

impl SubtaskReport {
    /// Demonstrations that led to a correct task.
    pub fn correct_demos(&self) -> usize {
        self.demos
            .iter()
            .filter(|(_, o)| *o == Outcome::Success)
            .count()
    }
    /// Successful reproductions.
    pub fn successes(&self) -> usize {
        self.runs
            .iter()
            .filter(|r| r.outcome == Outcome::Success)
            .count()
    }
}

/// A task's name in tables.
pub fn task_name(t: Task) -> String {
    match t {
        Task::Reach(r) => format!("reach {}", r.name()),
        Task::Push => "push 45 cm".to_string(),
    }
}

/// Randomised reproductions of a model.
pub fn reproductions(
    robot: &RobotModel,
    model: &[u8],
    t: Task,
    count: usize,
    seed: u64,
    tamper: &Tamper,
) -> Result<Vec<Run>, ExperimentError> {
    let mut rng = StdRng::seed_from_u64(seed);
    let vars: Vec<Variation> = (0..count).map(|_| Variation::draw(&mut rng)).collect();
    vars.par_iter()
        .map(|v| reproduce(robot, model, t, v, tamper))
        .collect()
}

/// Run one subtask on demonstrations `(person, path)`: judge each demonstration, learn from all,
/// reproduce, and the learning curves for everyone and (where a person has several) for each person.
pub fn run_subtask(
    t: Task,
    demos: &[(usize, JointTrajectory)],
    cfg: &ExperimentConfig,
    mut log: impl FnMut(&str),
) -> Result<SubtaskReport, ExperimentError> {
    let robot = RobotModel::smart5();
    let name = task_name(t);
    let outcomes: Vec<(usize, Outcome)> = demos
        .par_iter()
        .map(|(w, j)| play(&robot, t, j).map(|r| (*w, r.outcome)))
        .collect::<Result<_, _>>()?;
    let correct = outcomes
        .iter()
        .filter(|(_, o)| *o == Outcome::Success)
        .count();
    log(&format!(
        "{name}: {} demonstrations, {correct} led to a correct task; learning from all",
        demos.len()
    ));
    let paths: Vec<JointTrajectory> = demos.iter().map(|(_, j)| j.clone()).collect();
    let (model, k) = learn(&paths, &cfg.train)?;
    let runs = reproductions(
        &robot,
        &model,
        t,
        cfg.reproductions,
        cfg.protocol.seed ^ 0xA5A5,
        &Tamper::default(),
    )?;
    let ok = runs
        .iter()
        .filter(|r| r.outcome == Outcome::Success)
        .count();
    log(&format!(
        "{name}: K = {k}, {ok}/{} reproductions correct; learning curves",
        runs.len()
    ));
    let mut several = Vec::new();
    for (i, o) in orderings(paths.len(), cfg.orderings, cfg.protocol.seed)
        .iter()
        .enumerate()
    {
        several.push(learning_curve(
            &robot,
            t,
            &paths,
            o,
            &cfg.protocol,
            i as u64,
        )?);
        log(&format!(
            "{name}: everyone, ordering {}/{}",
            i + 1,
            cfg.orderings
        ));
    }
    let mut people: Vec<usize> = demos.iter().map(|(w, _)| *w).collect();
    people.sort_unstable();
    people.dedup();
    let mut single = Vec::new();
    if people.len() > 1 {
        for &w in &people {
            let mine: Vec<JointTrajectory> = demos
                .iter()
                .filter(|(p, _)| *p == w)
                .map(|(_, j)| j.clone())
                .collect();
            for (i, o) in orderings(
                mine.len(),
                cfg.orderings,
                cfg.protocol.seed ^ (w as u64 + 1),
            )
            .iter()
            .enumerate()
            {
                // curves 0.. are everyone's; each person's own from (person + 1) << 32
                let curve = ((w as u64 + 1) << 32) + i as u64;
                single.push((
                    w,
                    learning_curve(&robot, t, &mine, o, &cfg.protocol, curve)?,
                ));
            }
            log(&format!("{name}: person {} alone", w + 1));
        }
    }
    Ok(SubtaskReport {
        task: t,
        demos: outcomes,
        k,
        model,
        runs,
        several,
        single,
    })
}

/// A negative control's result.
#[derive(Clone, Debug)]
pub struct Control {
    /// What was changed.
    pub name: String,
    /// The failure it must produce.
    pub expect: Outcome,
    /// Its reproductions.
    pub runs: Vec<Run>,
}

/// Count outcomes.
pub fn tally(outcomes: impl IntoIterator<Item = Outcome>) -> Vec<(Outcome, usize)> {
    let mut c = [0usize; 6];
    for o in outcomes {
        c[Outcome::ALL.iter().position(|x| *x == o).unwrap_or(0)] += 1;
    }
    Outcome::ALL
        .iter()
        .zip(c)
        .filter(|(_, n)| *n > 0)
        .map(|(o, n)| (*o, n))
        .collect()
}

fn tally_text(outcomes: impl IntoIterator<Item = Outcome>) -> String {
    let t = tally(outcomes);
    if t.is_empty() {
        return "-".to_string();
    }
    t.iter()
        .map(|(o, n)| format!("{} {n}", o.name()))
        .collect::<Vec<_>>()
        .join(", ")
}

fn needed_text(curves: &[Vec<CurvePoint>]) -> String {
    if curves.is_empty() {
        return "-".to_string();
    }
    let n: Vec<Option<usize>> = curves.iter().map(|c| needed(c)).collect();
    let show = |x: Option<usize>| x.map_or("> tried".to_string(), |v| v.to_string());
    format!("{} / {}", show(median_needed(&n)), show(worst_needed(&n)))
}

/// Push distances of a report's reproductions, m.
pub fn push_distances(r: &SubtaskReport) -> Vec<f64> {
    r.runs.iter().map(Run::pushed).collect()
}

/// p(n) pooled over the orderings, everyone's and one person's, each with its Wilson 95 %
/// interval (Markdown): the figures' curves as numbers.
fn curve_table(rows: &[SubtaskReport]) -> String {
    let cell = |c: Option<&(usize, usize, usize)>| {
        c.map_or("-".to_string(), |&(_, k, m)| {
            let (lo, hi) = wilson(k, m);
            format!("{k}/{m} ({lo:.2}-{hi:.2})")
        })
    };
    let mut s = String::new();
    for r in rows {
        let all = pooled(&r.several.iter().collect::<Vec<_>>());
        let one = pooled(&r.single.iter().map(|(_, c)| c).collect::<Vec<_>>());
        s += &format!(
            "\n{}: p(n), successes / runs pooled over the orderings (Wilson 95 % interval):\n\n| n | everyone | one person |\n|---|---|---|\n",
            task_name(r.task)
        );
        for (i, a) in all.iter().enumerate() {
            s += &format!("| {} | {} | {} |\n", a.0, cell(Some(a)), cell(one.get(i)));
        }
    }
    s
}

/// The results in Markdown: per subtask, the demonstrations, the reproductions, the
/// demonstrations needed; p(n) with its intervals; push distances; negative controls.
pub fn results_markdown(
    rows: &[SubtaskReport],
    controls: &[Control],
    cfg: &ExperimentConfig,
) -> String {
    let mut s = String::from(
        "| subtask | demonstrations | led to a correct task (by person) | K (BIC) | reproductions correct | failures | demonstrations needed, one person (median / worst) | everyone (median / worst) |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let mut by = [0usize; 3];
        for (w, o) in &r.demos {
            if *o == Outcome::Success && *w < 3 {
                by[*w] += 1;
            }
        }
        let singles: Vec<Vec<CurvePoint>> = r.single.iter().map(|(_, c)| c.clone()).collect();
        s += &format!(
            "| {} | {} | {} ({}) | {} | {}/{} | {} | {} | {} |\n",
            task_name(r.task),
            r.demos.len(),
            r.correct_demos(),
            by.map(|v| v.to_string()).join(" + "),
            r.k,
            r.successes(),
            r.runs.len(),
            tally_text(
                r.runs
                    .iter()
                    .map(|x| x.outcome)
                    .filter(|o| *o != Outcome::Success)
            ),
            needed_text(&singles),
            needed_text(&r.several),
        );
    }
    if rows.iter().any(|r| !r.single.is_empty()) {
        s += "\nDemonstrations needed when learning from one person alone (median / worst over orderings):\n\n| subtask | person 1 (1.60 m) | person 2 (1.75 m) | person 3 (1.90 m) |\n|---|---|---|---|\n";
        for r in rows.iter().filter(|r| !r.single.is_empty()) {
            let of = |w: usize| -> Vec<Vec<CurvePoint>> {
                r.single
                    .iter()
                    .filter(|(p, _)| *p == w)
                    .map(|(_, c)| c.clone())
                    .collect()
            };
            s += &format!(
                "| {} | {} | {} | {} |\n",
                task_name(r.task),
                needed_text(&of(0)),
                needed_text(&of(1)),
                needed_text(&of(2))
            );
        }
    }
    s += &curve_table(rows);
    s += "\nWhat the demonstrations' own paths did in the world:\n\n| subtask | outcomes |\n|---|---|\n";
    for r in rows {
        s += &format!(
            "| {} | {} |\n",
            task_name(r.task),
            tally_text(r.demos.iter().map(|d| d.1))
        );
    }
    for r in rows.iter().filter(|r| r.task == Task::Push) {
        let d: Vec<f64> = push_distances(r).iter().map(|x| x * 100.0).collect();
        let (mean, sd, min, max) = stats(&d);
        s += &format!(
            "\n{}: box pushed over {} reproductions: mean {mean:.3} +- {sd:.3} cm (sd), range {min:.3} to {max:.3} cm\n",
            task_name(r.task),
            d.len()
        );
    }
    if !controls.is_empty() {
        s += "\nNegative controls (each must fail):\n\n| control | expected | outcomes | failed |\n|---|---|---|---|\n";
        for c in controls {
            let failed = c
                .runs
                .iter()
                .filter(|r| r.outcome != Outcome::Success)
                .count();
            s += &format!(
                "| {} | {} | {} | {}/{} |\n",
                c.name,
                c.expect.name(),
                tally_text(c.runs.iter().map(|r| r.outcome)),
                failed,
                c.runs.len()
            );
        }
    }
    s += &beside_paper(rows);
    s += &format!(
        "\nProtocol: {} random orderings per curve, n = 1..={}, {} randomised reproductions per n; \
         the model of every demonstration: {} reproductions.\n",
        cfg.orderings, cfg.protocol.n_max, cfg.protocol.reproductions, cfg.reproductions
    );
    s
}

/// This experiment's rows of the comparison with the seed paper (Markdown).
pub fn beside_paper(rows: &[SubtaskReport]) -> String {
    let demos: usize = rows.iter().map(|r| r.demos.len()).sum();
    let correct: usize = rows.iter().map(SubtaskReport::correct_demos).sum();
    let runs: usize = rows.iter().map(|r| r.runs.len()).sum();
    let ok: usize = rows.iter().map(SubtaskReport::successes).sum();
    let push = rows.iter().any(|r| r.task == Task::Push);
    let mut s = String::from(
        "\nBeside the paper:\n\n| figure | paper (Gazebo, 3 people) | smart5 (this run) |\n|---|---|---|\n",
    );
    s += &format!(
        "| demonstrations that led to a correct task | 107 of 180 (both tasks) | {correct} of {demos} ({}) |\n",
        if push { "push" } else { "reach" }
    );
    s += &format!(
        "| {} reproductions correct | {} | {ok} of {runs} |\n",
        if push { "push" } else { "reach" },
        if push { "25 of 25" } else { "60 of 60" }
    );
    if let Some(r) = rows.iter().find(|r| r.task == Task::Push) {
        let d: Vec<f64> = push_distances(r).iter().map(|x| x * 100.0).collect();
        let (mean, sd, min, max) = stats(&d);
        s += &format!(
            "| push distance over {} runs | 44.286 to 46.542 cm, 45.011 +- 0.402 cm | {min:.3} to {max:.3} cm, {mean:.3} +- {sd:.3} cm |\n",
            d.len()
        );
    }
    let all: Vec<Vec<CurvePoint>> = rows.iter().flat_map(|r| r.several.clone()).collect();
    let one: Vec<Vec<CurvePoint>> = rows
        .iter()
        .flat_map(|r| r.single.iter().map(|(_, c)| c.clone()))
        .collect();
    s += &format!(
        "| demonstrations needed, worst case | 11 | {} (everyone, over subtasks and orderings) |\n",
        worst_needed(&all.iter().map(|c| needed(c)).collect::<Vec<_>>())
            .map_or("more than tried".to_string(), |n| n.to_string())
    );
    if !one.is_empty() {
        s += &format!(
            "| one person against everyone (median demonstrations needed) | one person needs fewer | one person {}, everyone {} |\n",
            median_needed(&one.iter().map(|c| needed(c)).collect::<Vec<_>>())
                .map_or("more than tried".to_string(), |n| n.to_string()),
            median_needed(&all.iter().map(|c| needed(c)).collect::<Vec<_>>())
                .map_or("more than tried".to_string(), |n| n.to_string()),
        );
    }
    s
}
