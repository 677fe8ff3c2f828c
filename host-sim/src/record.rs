//! `smart5 record`: every frame on a SocketCAN interface into a candump log, with the kernel's
//! timestamps, an enlarged receive buffer, the kernel's drop counter, and frames written in the order
//! of their timestamps (see [`REORDER_WINDOW_US`]).

use crate::RunError;
use crate::bus::socketcan::open_iface;
use smart5_trace::candump::TraceWriter;
use socketcan::Socket;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// When [`record`] stops.
#[derive(Clone, Copy, Debug, Default)]
pub struct RecordUntil {
    /// After this long in all.
    pub duration: Option<Duration>,
    /// After this long without a frame.
    pub idle: Option<Duration>,
    /// When this flag is set (a Ctrl-C handler sets it), within 50 ms.
    pub stop: Option<&'static std::sync::atomic::AtomicBool>,
    /// The receive buffer to ask for, bytes (0: [`RECORD_RCVBUF`]).
    pub receive_buffer: usize,
}

/// What [`record`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RecordRun {
    /// Frames written.
    pub frames: u64,
    /// The socket's receive buffer, bytes (what a burst can queue before the kernel drops frames).
    pub receive_buffer: usize,
    /// Whether the timestamps are the kernel's (arrival at the socket) rather than read time.
    pub kernel_timestamps: bool,
    /// Frames the kernel dropped because the receive queue was full (its SO_RXQ_OVFL counter, as of
    /// the last frame received); `None` where the socket does not report it.
    pub kernel_drops: Option<u64>,
    /// What ended it.
    pub ended: smart5_trace::candump::RecordEnd,
    /// Frames still queued when it was to end, read before it did.
    pub drained: u64,
}

/// Receive buffer a recorder asks for by default: room for tens of thousands of queued frames.
pub const RECORD_RCVBUF: usize = 32 << 20;

/// Frames are written in the order of their kernel timestamps, held back this long: on vcan with
/// several CPUs a frame's delivery to one socket can overtake an earlier frame's (each receiver is
/// served in the sender's context, and a sender preempted between two receivers delays the second),
/// so a socket's queue order is not the bus order; the timestamp, taken once per frame, is. 100 ms
/// was not enough with both cores busy under emulation (a next cycle's setpoint recorded before the
/// previous cycle's last feedback); 2 s is, and costs only the memory of 2 s of frames.
pub const REORDER_WINDOW_US: u64 = 2_000_000;

/// What a received frame is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum FrameKind {
    Data,
    Remote,
    Error,
}

/// One received frame, owned, waiting in the reorder window.
#[derive(Clone, Copy)]
struct Held {
    t_us: u64,
    kind: FrameKind,
    id: u32,
    extended: bool,
    len: u8,
    data: [u8; 8],
}

impl Held {
    /// A `struct can_frame` as the kernel delivers it (16 bytes, CAN_MTU): identifier and flags in
    /// native byte order, length, three bytes of padding, data.
    fn from_can_mtu(b: &[u8; 16], t_us: u64) -> Self {
        let raw = u32::from_ne_bytes([b[0], b[1], b[2], b[3]]);
        let extended = raw & libc::CAN_EFF_FLAG != 0;
        let kind = if raw & libc::CAN_ERR_FLAG != 0 {
            FrameKind::Error
        } else if raw & libc::CAN_RTR_FLAG != 0 {
            FrameKind::Remote
        } else {
            FrameKind::Data
        };
        let id = if extended || kind == FrameKind::Error {
            raw & libc::CAN_EFF_MASK
        } else {
            raw & libc::CAN_SFF_MASK
        };
        let mut data = [0u8; 8];
        data.copy_from_slice(&b[8..16]);
        Self {
            t_us,
            kind,
            id,
            extended: extended && kind != FrameKind::Error,
            len: b[4].min(8),
            data,
        }
    }

    fn write(&self, trace: &mut TraceWriter) -> std::io::Result<()> {
        use smart5_trace::candump::AnyFrame;
        let data = &self.data[..usize::from(self.len.min(8))];
        let any = match self.kind {
            FrameKind::Error => AnyFrame::Error {
                class: self.id & 0x1FFF_FFFF,
                data,
            },
            FrameKind::Remote => AnyFrame::Remote {
                id: self.id,
                extended: self.extended,
                dlc: self.len,
            },
            FrameKind::Data => AnyFrame::Data {
                id: self.id,
                extended: self.extended,
                data,
            },
        };
        trace.record_any(self.t_us, any)
    }
}

/// Frames held back to be written in timestamp order (see [`REORDER_WINDOW_US`]).
#[derive(Default)]
struct Reorder(VecDeque<Held>);

impl Reorder {
    /// Take in a frame; write what the newest frame's time puts outside the window.
    fn insert(&mut self, h: Held, trace: &mut TraceWriter) -> std::io::Result<()> {
        // in timestamp order (stable: equal times keep their arrival order)
        let pos = self
            .0
            .iter()
            .rposition(|o| o.t_us <= h.t_us)
            .map_or(0, |p| p + 1);
        self.0.insert(pos, h);
        let newest = self.0.back().map_or(h.t_us, |h| h.t_us);
        if self
            .0
            .front()
            .is_some_and(|o| o.t_us.saturating_add(REORDER_WINDOW_US) < newest)
        {
            self.write_older_than(trace, Some(newest.saturating_sub(REORDER_WINDOW_US)))?;
        }
        Ok(())
    }

    /// Write the frames older than `limit` (all: `None`), and flush.
    fn write_older_than(
        &mut self,
        trace: &mut TraceWriter,
        limit: Option<u64>,
    ) -> std::io::Result<()> {
        while let Some(h) = self.0.front() {
            if limit.is_some_and(|l| h.t_us >= l) {
                break;
            }
            h.write(trace)?;
            self.0.pop_front();
        }
        trace.flush()
    }
}

/// The wall clock, µs since the epoch (the kernel timestamps' clock).
fn wall_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_micros() as u64
}

/// A recorder's socket, set up: blocking reads that wake every 50 ms, every error frame, the
/// largest receive buffer it can have, kernel timestamps and the drop counter where available.
struct RecorderSocket {
    sock: socketcan::CanSocket,
    receive_buffer: usize,
    kernel_timestamps: bool,
    overflow_counter: bool,
}

impl RecorderSocket {
    fn open(iface: &str, want_buffer: usize) -> Result<Self, RunError> {
        use socketcan::SocketOptions;
        let err = |source: std::io::Error| RunError::Socket {
            iface: iface.to_string(),
            source,
        };
        let sock = open_iface(iface)?;
        sock.set_nonblocking(false).map_err(err)?;
        let _ = sock.set_error_filter_accept_all();
        let raw = sock.as_raw_socket();
        let want = if want_buffer == 0 {
            RECORD_RCVBUF
        } else {
            want_buffer
        };
        // SO_RCVBUFFORCE (root) lifts rmem_max; without it the kernel caps SO_RCVBUF there
        if sock
            .set_socket_option_int(
                libc::SOL_SOCKET,
                libc::SO_RCVBUFFORCE,
                libc::c_int::try_from(want).unwrap_or(libc::c_int::MAX),
            )
            .is_err()
        {
            let _ = raw.set_recv_buffer_size(want);
        }
        let receive_buffer = raw.recv_buffer_size().unwrap_or(0);
        let kernel_timestamps = sock.set_recv_timestamp(true).is_ok();
        let overflow_counter = sock
            .set_socket_option_int(libc::SOL_SOCKET, libc::SO_RXQ_OVFL, 1)
            .is_ok();
        // wake at least this often to check the stop conditions
        sock.set_read_timeout(Duration::from_millis(50))
            .map_err(err)?;
        Ok(Self {
            sock,
            receive_buffer,
            kernel_timestamps,
            overflow_counter,
        })
    }

    /// Receive one frame into `buf`: (its length, its kernel timestamp µs if it carried one);
    /// updates `drops` from the kernel's counter when the frame carries it.
    #[expect(
        clippy::ptr_arg,
        reason = "nix's recvmsg takes its control buffer as a Vec"
    )]
    fn receive(
        &self,
        buf: &mut [u8; 72],
        cmsg: &mut Vec<u8>,
        drops: &mut Option<u64>,
    ) -> std::io::Result<(usize, Option<u64>)> {
        use nix::sys::socket::ControlMessageOwned as Cm;
        let fd = std::os::fd::AsRawFd::as_raw_fd(&self.sock);
        let mut iov = [std::io::IoSliceMut::new(buf)];
        let m = nix::sys::socket::recvmsg::<()>(
            fd,
            &mut iov,
            Some(cmsg),
            nix::sys::socket::MsgFlags::empty(),
        )
        .map_err(std::io::Error::from)?;
        let mut stamp = None;
        if let Ok(cs) = m.cmsgs() {
            for c in cs {
                match c {
                    Cm::ScmTimestampns(ts) => {
                        stamp = Some(
                            u64::try_from(ts.tv_sec()).unwrap_or(0) * 1_000_000
                                + u64::try_from(ts.tv_nsec()).unwrap_or(0) / 1000,
                        );
                    }
                    Cm::ScmTimestamp(tv) => {
                        stamp = Some(
                            u64::try_from(tv.tv_sec()).unwrap_or(0) * 1_000_000
                                + u64::try_from(tv.tv_usec()).unwrap_or(0),
                        );
                    }
                    Cm::RxqOvfl(n) => *drops = Some(u64::from(n)),
                    _ => {}
                }
            }
        }
        Ok((m.bytes, stamp))
    }
}

/// Which of `until`'s conditions holds now, if any.
fn stop_condition(
    until: &RecordUntil,
    start: Instant,
    silence: &mut crate::idle::IdleClock,
) -> Option<smart5_trace::candump::RecordEnd> {
    use smart5_trace::candump::RecordEnd;
    if until.duration.is_some_and(|d| start.elapsed() > d) {
        Some(RecordEnd::Duration)
    } else if let Some(d) = until.idle.filter(|d| silence.idle() > *d) {
        Some(RecordEnd::Idle {
            after_ms: u64::try_from(d.as_millis()).unwrap_or(u64::MAX),
        })
    } else if until
        .stop
        .is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
    {
        Some(RecordEnd::Stopped)
    } else {
        None
    }
}

/// Record every frame on `iface` (data, remote, error; standard and extended identifiers) into
/// `trace` until `until`. Reads block in the kernel (no polling gaps), the receive buffer is enlarged
/// (beyond `rmem_max` when running as root), and each frame carries the kernel's arrival timestamp
/// where the socket provides one; frames are then written in timestamp order (see
/// [`REORDER_WINDOW_US`]). It never ends while frames it has not read are queued: once a stop
/// condition holds, it reads what is still queued (counted in [`RecordRun::drained`]) and then ends.
pub fn record(
    iface: &str,
    trace: &mut TraceWriter,
    until: RecordUntil,
) -> Result<RecordRun, RunError> {
    let rs = RecorderSocket::open(iface, until.receive_buffer)?;
    let start = Instant::now();
    // reads wait 50 ms at most (crate::idle)
    let mut silence = crate::idle::IdleClock::new(Duration::from_millis(100));
    let mut held = Reorder::default();
    let mut drops: Option<u64> = rs.overflow_counter.then_some(0);
    // SO_TIMESTAMPNS (what socketcan's set_recv_timestamp enables) arrives as a timespec
    let mut cmsg = nix::cmsg_space!(nix::sys::time::TimeSpec, u32);
    let mut unstamped = 0u64;
    // CANFD_MTU: a larger frame than can_frame arrives only with CAN_RAW_FD_FRAMES, never set here
    let mut buf = [0u8; 72];
    let mut ending: Option<smart5_trace::candump::RecordEnd> = None;
    let mut drained = 0u64;
    loop {
        match rs.receive(&mut buf, &mut cmsg, &mut drops) {
            Ok((n, stamp)) => {
                silence.heard();
                drained += u64::from(ending.is_some());
                if stamp.is_none() {
                    unstamped = unstamped.saturating_add(1);
                }
                let t_us = stamp
                    .filter(|_| rs.kernel_timestamps)
                    .unwrap_or_else(wall_us);
                let Some(frame) = buf.first_chunk::<16>().filter(|_| n == 16) else {
                    continue; // not a classic CAN frame
                };
                held.insert(Held::from_can_mtu(frame, t_us), trace)?;
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                if ending.is_some() {
                    break; // the queue is empty
                }
                // 50 ms of silence: what is older than the window on the wall clock (the
                // timestamps' clock) can no longer be overtaken; a sender preempted mid-delivery
                // may still bring an older frame than the rest
                held.write_older_than(trace, Some(wall_us().saturating_sub(REORDER_WINDOW_US)))?;
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                return Err(RunError::Socket {
                    iface: iface.to_string(),
                    source: e,
                });
            }
        }
        if ending.is_none() {
            ending = stop_condition(&until, start, &mut silence);
            if ending.is_some() {
                rs.sock
                    .set_nonblocking(true)
                    .map_err(|source| RunError::Socket {
                        iface: iface.to_string(),
                        source,
                    })?;
            }
        }
    }
    held.write_older_than(trace, None)?;
    Ok(RecordRun {
        frames: trace.frames,
        receive_buffer: rs.receive_buffer,
        // only if every frame carried the kernel's stamp
        kernel_timestamps: rs.kernel_timestamps && unstamped == 0,
        kernel_drops: drops,
        ended: ending.unwrap_or(smart5_trace::candump::RecordEnd::Stopped),
        drained,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `struct can_frame` as the kernel delivers it.
    fn can_mtu(raw_id: u32, len: u8, data: &[u8]) -> [u8; 16] {
        let mut b = [0u8; 16];
        b[..4].copy_from_slice(&raw_id.to_ne_bytes());
        b[4] = len;
        b[8..8 + data.len()].copy_from_slice(data);
        b
    }

    /// The trace line `h` becomes.
    fn line(h: &Held) -> String {
        struct Shared(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);
        impl std::io::Write for Shared {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                self.0
                    .lock()
                    .map_err(|_| std::io::ErrorKind::Other)?
                    .extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let out = std::sync::Arc::new(std::sync::Mutex::new(Vec::<u8>::new()));
        let mut w = TraceWriter::new(Box::new(Shared(out.clone())), "vcan0");
        h.write(&mut w).expect("write");
        w.flush().expect("flush");
        let bytes = out.lock().expect("lock").clone();
        String::from_utf8(bytes).expect("utf8")
    }

    #[test]
    fn when_kernel_frames_are_recorded_expect_candumps_spelling_for_each_kind() {
        let t = 1_700_000_000_123_456;
        let cases = [
            (
                can_mtu(0x182, 3, &[0xDE, 0xAD, 0x01]),
                "(1700000000.123456) vcan0 182#DEAD01\n",
            ),
            (
                can_mtu(0x123 | libc::CAN_RTR_FLAG, 0, &[]),
                "(1700000000.123456) vcan0 123#R\n",
            ),
            (
                can_mtu(0x1234_5678 | libc::CAN_EFF_FLAG, 1, &[0x00]),
                "(1700000000.123456) vcan0 12345678#00\n",
            ),
            (
                can_mtu(0x123 | libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG, 4, &[]),
                "(1700000000.123456) vcan0 00000123#R4\n",
            ),
            (
                can_mtu(0x004 | libc::CAN_ERR_FLAG, 8, &[0, 4, 0, 0, 0, 0, 0, 0]),
                "(1700000000.123456) vcan0 20000004#0004000000000000\n",
            ),
        ];
        for (raw, want) in cases {
            assert_eq!(line(&Held::from_can_mtu(&raw, t)), want);
        }
    }
}
