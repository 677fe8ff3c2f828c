//! The committed EDS file is what the object dictionary writes (regenerate it with
//! `cargo run -p can-protocol --example eds > can-protocol/smart5-cia402.eds`).

#[test]
fn when_the_dictionary_is_written_as_an_eds_expect_the_committed_file() {
    let mut s = String::new();
    can_protocol::cia402::eds::write(&mut s).expect("formats");
    let file = include_str!("../smart5-cia402.eds");
    assert!(
        s == file,
        "can-protocol/smart5-cia402.eds is stale: regenerate it with \
         `cargo run -p can-protocol --example eds > can-protocol/smart5-cia402.eds`"
    );
    // every object's section is there, with its entries
    for o in can_protocol::cia402::od::OBJECTS {
        assert!(
            file.contains(&format!("\n[{:04X}]\n", o.index)),
            "0x{:04X}",
            o.index
        );
    }
}
