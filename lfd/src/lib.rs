//! Learning from demonstration, the first half of the smart5 data flow: tracker recordings
//! ([`import`]: Kinect, Azure Kinect, OpenNI, BVH) -> skeleton demonstrations ([`skeleton`], or the
//! synthetic demonstrator [`synth`], or the experiments' people-like ones in `smart5-experiments`) -> retargeting onto axes 1-3 ([`retarget`], the seed paper's
//! Eq. 3-6, from the tracker's pose [`tracker`], with a report on each demonstration) ->
//! resampling by cubic spline to T points ([`resample`]), aligned in time by DTW ([`align`]) -> a Gaussian mixture by EM with K chosen
//! by BIC ([`gmm`]) -> the f64 GMR reference and the model file
//! `firmware-core` loads ([`gmr`]), and how faithfully the model reproduces the demonstrations
//! ([`fidelity`]). The tasks' geometry and the robot's inverse kinematics are in
//! [`task`].

pub mod align;
pub mod fidelity;
pub mod gmm;
pub mod gmr;
pub mod import;
pub mod resample;
pub mod retarget;
pub mod skeleton;
pub mod synth;
pub mod task;
pub mod text;
pub mod tracker;
pub mod train;
