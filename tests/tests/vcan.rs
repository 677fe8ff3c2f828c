//! The SocketCAN stack itself: frames sent on vcan0 through the `socketcan` crate come back.
#![cfg(feature = "vcan")]

use smart5_tests::can::open_or_skip;
use socketcan::{CanFrame, EmbeddedFrame, Frame, Socket, StandardId};
use std::time::Duration;

#[test]
fn vcan0_frames_sent_on_one_socket_arrive_on_another() {
    let (Some(tx), Some(rx)) = (open_or_skip("vcan0"), open_or_skip("vcan0")) else {
        return;
    };
    rx.set_read_timeout(Duration::from_secs(5))
        .expect("set timeout");
    let n = 1000u32;
    for i in 0..n {
        let id = StandardId::new(0x100 + (i % 0x100) as u16).expect("id");
        let frame = CanFrame::new(id, &i.to_le_bytes()).expect("frame");
        tx.write_frame(&frame).expect("write");
        let got = rx.read_frame().expect("read");
        assert_eq!(got.raw_id(), 0x100 + (i % 0x100));
        assert_eq!(got.data(), &i.to_le_bytes());
    }
    println!("vcan0: {n} frames sent and received through socketcan");
}
