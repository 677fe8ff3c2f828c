//! Synthetic demonstrations -> retarget -> train -> export, and the firmware's f32 GMR against this
//! crate's f64 reference on the exported model.

use firmware_core::ControllerGmr;
use lfd::retarget::retarget;
use lfd::skeleton::SensorToRobot;
use lfd::synth::{self};
use lfd::task::ReachTarget;
use lfd::task::Task;
use lfd::train::{TrainConfig, train};
use nalgebra::SVector;
use smart5_urdf::RobotModel;

#[test]
fn synthetic_reach_demonstrations_train_to_a_model_the_firmware_evaluates_like_the_reference() {
    let robot = RobotModel::smart5();
    let demos: Vec<_> = synth::demonstrations(&robot, Task::Reach(ReachTarget::RightBottom), 3, 11)
        .into_iter()
        .map(|(_, d)| retarget(&d, &SensorToRobot::default(), &robot))
        .collect();
    let cfg = TrainConfig {
        points: 300,
        k_min: 1,
        k_max: 6,
        ..Default::default()
    };
    let trained = train(&demos, &cfg, |_| {}).expect("train");
    let k = trained.fit.gmm.weights.len();
    println!(
        "BIC picked K = {k}: {:?}",
        trained
            .table
            .iter()
            .map(|r| (r.k, r.bic.round()))
            .collect::<Vec<_>>()
    );
    assert!(k >= 2, "a reach has more than one phase");
    let bytes = lfd::gmr::export(&trained.fit.gmm, trained.span.0, trained.span.1).expect("export");

    let g = ControllerGmr::<3>::from_bytes(&bytes).expect("firmware loads the export");
    assert_eq!(g.components(), k);
    for i in 0..=50 {
        let t = trained.span.1 * i as f64 / 50.0;
        let r = lfd::gmr::regress(&trained.fit.gmm, 1, &[t]).expect("reference");
        let (o, c) = g
            .eval_with_covariance(&SVector::<f32, 1>::new(t as f32))
            .expect("eval");
        for a in 0..3 {
            let scale = r.mean.amax().max(1.0);
            assert!(
                (f64::from(o.mean[a]) - r.mean[a]).abs() <= 1e-4 * scale,
                "t={t} axis {a}: {} vs {}",
                o.mean[a],
                r.mean[a]
            );
            let cs = r.cov.amax().max(1e-6);
            assert!(
                (f64::from(c.exact[(a, a)]) - r.cov[(a, a)]).abs() <= 1e-3 * cs + 1e-7,
                "cov t={t}"
            );
        }
    }
}
