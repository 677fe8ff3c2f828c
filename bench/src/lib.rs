//! smart5's benchmarks (nothing to link: the code is in `benches/` and `examples/`).
//!
//! Place in the data flow: beside it, measuring it. `cargo bench -p smart5-bench --bench core` times
//! the control-cycle pieces (GMR, limiter, frames, controller and drive steps, EM) with criterion;
//! `examples/bench_peer.rs` is this project's side of the Python comparisons in this folder
//! (`em_compare.py`, `gmr_compare.py`), which run it and a Python peer in the same run.
//! `scripts/bench` runs them all and writes BENCHMARKS.md.
