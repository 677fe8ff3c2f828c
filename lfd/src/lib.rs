//! Learning from demonstration: skeleton demonstrations -> retargeting to axes 1-3 -> spline
//! resampling -> GMM by EM with K chosen by BIC -> the f64 GMR reference -> the model file that
//! `firmware-core` loads. Place in the data flow: the first half, upstream of the controller.
//!
//! Not implemented yet (issue 8): this crate is an empty placeholder today.
