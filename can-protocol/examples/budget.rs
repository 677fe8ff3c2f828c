//! Prints the per-cycle bus budget: this protocol against CiA 402 CSP, at 1 Mbit/s, worst case.
use can_protocol::budget::cycle_budget;

fn main() {
    println!(
        "{:<70} {:>6} {:>10}",
        "6-axis cycle at 1 Mbit/s, worst case", "frames", "us/cycle"
    );
    for row in cycle_budget(1_000_000) {
        println!("{:<70} {:>6} {:>10.1}", row.name, row.frames, row.worst_us);
    }
}
