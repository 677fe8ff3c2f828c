//! Print the CiA 402 axis node's EDS file (`can-protocol/smart5-cia402.eds` is this output):
//! `cargo run -p can-protocol --example eds > can-protocol/smart5-cia402.eds`.

fn main() {
    let mut s = String::new();
    if can_protocol::cia402::eds::write(&mut s).is_err() {
        eprintln!("eds: could not format the data sheet");
        std::process::exit(1);
    }
    print!("{s}");
}
