//! The SDO server's protocol (CiA 301): expedited and segmented uploads and downloads, abort codes.
//! Block transfers are refused with [`Abort::COMMAND`] (a client then falls back to segmented).
//!
//! The server knows the protocol only; what an entry holds and may take is the [`Objects`] it is
//! given (the drive's dictionary), so the same server serves any dictionary.

/// An SDO abort code (CiA 301, table 22).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Abort(pub u32);

impl Abort {
    /// Toggle bit not alternated.
    pub const TOGGLE: Abort = Abort(0x0503_0000);
    /// Client/server command specifier not valid or unknown.
    pub const COMMAND: Abort = Abort(0x0504_0001);
    /// Out of memory.
    pub const MEMORY: Abort = Abort(0x0504_0005);
    /// Attempt to write a read-only object.
    pub const READ_ONLY: Abort = Abort(0x0601_0002);
    /// Object does not exist in the object dictionary.
    pub const NO_OBJECT: Abort = Abort(0x0602_0000);
    /// Object cannot be mapped to the PDO.
    pub const NOT_MAPPABLE: Abort = Abort(0x0604_0041);
    /// The number and length of the objects to be mapped would exceed the PDO length.
    pub const PDO_LENGTH: Abort = Abort(0x0604_0042);
    /// Data type does not match: length of service parameter does not match.
    pub const LENGTH: Abort = Abort(0x0607_0010);
    /// Length of service parameter too high.
    pub const TOO_LONG: Abort = Abort(0x0607_0012);
    /// Length of service parameter too low.
    pub const TOO_SHORT: Abort = Abort(0x0607_0013);
    /// Sub-index does not exist.
    pub const NO_SUBINDEX: Abort = Abort(0x0609_0011);
    /// Invalid value for parameter (download only).
    pub const VALUE: Abort = Abort(0x0609_0030);
    /// Value of parameter written too high.
    pub const TOO_HIGH: Abort = Abort(0x0609_0031);
    /// Value of parameter written too low.
    pub const TOO_LOW: Abort = Abort(0x0609_0032);
    /// Data cannot be transferred or stored because of the present device state.
    pub const DEVICE_STATE: Abort = Abort(0x0800_0022);

    /// What the code means, in CiA 301's words; `None` for a code not listed here.
    pub const fn meaning(self) -> Option<&'static str> {
        Some(match self {
            Abort::TOGGLE => "toggle bit not alternated",
            Abort::COMMAND => "command specifier not valid or unknown",
            Abort::MEMORY => "out of memory",
            Abort::READ_ONLY => "attempt to write a read-only object",
            Abort::NO_OBJECT => "object does not exist in the object dictionary",
            Abort::NOT_MAPPABLE => "object cannot be mapped to the PDO",
            Abort::PDO_LENGTH => "mapped objects would exceed the PDO length",
            Abort::LENGTH => "length of service parameter does not match",
            Abort::TOO_LONG => "length of service parameter too high",
            Abort::TOO_SHORT => "length of service parameter too low",
            Abort::NO_SUBINDEX => "sub-index does not exist",
            Abort::VALUE => "invalid value for parameter",
            Abort::TOO_HIGH => "value of parameter written too high",
            Abort::TOO_LOW => "value of parameter written too low",
            Abort::DEVICE_STATE => "cannot be stored in the present device state",
            _ => return None,
        })
    }
}

/// Largest entry the server moves in one transfer, bytes (the longest string of the dictionary fits).
pub const MAX: usize = 64;

/// An object dictionary as the SDO server sees it.
pub trait Objects {
    /// Read an entry into `buf`; its length in bytes.
    fn upload(&mut self, index: u16, sub: u8, buf: &mut [u8; MAX]) -> Result<usize, Abort>;
    /// Write an entry (all of its bytes).
    fn download(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), Abort>;
}

#[derive(Clone, Copy, Debug)]
enum Transfer {
    Idle,
    Upload {
        mux: [u8; 3],
        buf: [u8; MAX],
        len: usize,
        pos: usize,
        toggle: bool,
    },
    Download {
        mux: [u8; 3],
        buf: [u8; MAX],
        size: Option<usize>,
        pos: usize,
        toggle: bool,
    },
}

/// One node's SDO server: at most one transfer at a time, as CiA 301 has it.
#[derive(Clone, Copy, Debug)]
pub struct Server {
    transfer: Transfer,
}

impl core::default::Default for Server {
    fn default() -> Self {
        Self::new()
    }
}

fn mux_of(req: &[u8; 8]) -> [u8; 3] {
    [req[1], req[2], req[3]]
}

fn index_of(mux: [u8; 3]) -> (u16, u8) {
    (u16::from_le_bytes([mux[0], mux[1]]), mux[2])
}

/// The abort response for `mux`.
pub fn abort_frame(mux: [u8; 3], code: Abort) -> [u8; 8] {
    let c = code.0.to_le_bytes();
    [0x80, mux[0], mux[1], mux[2], c[0], c[1], c[2], c[3]]
}

impl Server {
    /// Idle.
    pub const fn new() -> Self {
        Self {
            transfer: Transfer::Idle,
        }
    }

    /// Whether a segmented transfer is under way.
    pub fn busy(&self) -> bool {
        !matches!(self.transfer, Transfer::Idle)
    }

    /// Take one request (the payload of a frame on 0x600 + node); the response to send, if any (a
    /// client's abort gets none). A request that is not 8 bytes long is refused.
    pub fn on_request(&mut self, payload: &[u8], od: &mut dyn Objects) -> Option<[u8; 8]> {
        let Ok(req) = <[u8; 8]>::try_from(payload) else {
            self.transfer = Transfer::Idle;
            return Some(abort_frame([0; 3], Abort::COMMAND));
        };
        let ccs = req[0] >> 5;
        let r = match ccs {
            1 => self.initiate_download(&req, od),
            0 => self.download_segment(&req, od),
            2 => self.initiate_upload(&req, od),
            3 => self.upload_segment(&req),
            4 => {
                self.transfer = Transfer::Idle;
                return None;
            }
            // block upload (5), block download (6), and 7: not served
            _ => Err(Abort::COMMAND),
        };
        Some(match r {
            Ok(resp) => resp,
            Err(code) => {
                let mux = match self.transfer {
                    Transfer::Upload { mux, .. } | Transfer::Download { mux, .. }
                        if ccs == 0 || ccs == 3 =>
                    {
                        mux
                    }
                    _ => mux_of(&req),
                };
                self.transfer = Transfer::Idle;
                abort_frame(mux, code)
            }
        })
    }

    fn initiate_download(&mut self, req: &[u8; 8], od: &mut dyn Objects) -> Result<[u8; 8], Abort> {
        let mux = mux_of(req);
        let (index, sub) = index_of(mux);
        let (expedited, sized) = (req[0] & 0x02 != 0, req[0] & 0x01 != 0);
        self.transfer = Transfer::Idle;
        let ok = [0x60, mux[0], mux[1], mux[2], 0, 0, 0, 0];
        if expedited {
            let n = if sized {
                4usize.saturating_sub(usize::from((req[0] >> 2) & 0x03))
            } else {
                4
            };
            let data = req.get(4..4usize.saturating_add(n)).ok_or(Abort::COMMAND)?;
            od.download(index, sub, data)?;
            return Ok(ok);
        }
        let size = if sized {
            let s = u32::from_le_bytes([req[4], req[5], req[6], req[7]]) as usize;
            if s > MAX {
                return Err(Abort::TOO_LONG);
            }
            Some(s)
        } else {
            None
        };
        self.transfer = Transfer::Download {
            mux,
            buf: [0; MAX],
            size,
            pos: 0,
            toggle: false,
        };
        Ok(ok)
    }

    fn download_segment(&mut self, req: &[u8; 8], od: &mut dyn Objects) -> Result<[u8; 8], Abort> {
        let Transfer::Download {
            mux,
            mut buf,
            size,
            pos,
            toggle,
        } = self.transfer
        else {
            return Err(Abort::COMMAND);
        };
        let t = req[0] & 0x10 != 0;
        if t != toggle {
            return Err(Abort::TOGGLE);
        }
        let n = 7usize.saturating_sub(usize::from((req[0] >> 1) & 0x07));
        let last = req[0] & 0x01 != 0;
        let end = pos.saturating_add(n);
        let seg = req.get(1..1usize.saturating_add(n)).ok_or(Abort::COMMAND)?;
        buf.get_mut(pos..end)
            .ok_or(Abort::TOO_LONG)?
            .copy_from_slice(seg);
        let resp = [0x20 | (u8::from(t) << 4), 0, 0, 0, 0, 0, 0, 0];
        if last {
            if size.is_some_and(|s| s != end) {
                return Err(Abort::LENGTH);
            }
            self.transfer = Transfer::Idle;
            let (index, sub) = index_of(mux);
            od.download(index, sub, buf.get(..end).ok_or(Abort::TOO_LONG)?)?;
        } else {
            self.transfer = Transfer::Download {
                mux,
                buf,
                size,
                pos: end,
                toggle: !toggle,
            };
        }
        Ok(resp)
    }

    fn initiate_upload(&mut self, req: &[u8; 8], od: &mut dyn Objects) -> Result<[u8; 8], Abort> {
        let mux = mux_of(req);
        let (index, sub) = index_of(mux);
        self.transfer = Transfer::Idle;
        let mut buf = [0u8; MAX];
        let len = od.upload(index, sub, &mut buf)?.min(MAX);
        if len <= 4 {
            let mut resp = [
                0x43 | (4u8.wrapping_sub(len as u8) << 2),
                mux[0],
                mux[1],
                mux[2],
                0,
                0,
                0,
                0,
            ];
            for (d, s) in resp.iter_mut().skip(4).zip(buf.iter().take(len)) {
                *d = *s;
            }
            return Ok(resp);
        }
        let s = (len as u32).to_le_bytes();
        self.transfer = Transfer::Upload {
            mux,
            buf,
            len,
            pos: 0,
            toggle: false,
        };
        Ok([0x41, mux[0], mux[1], mux[2], s[0], s[1], s[2], s[3]])
    }

    fn upload_segment(&mut self, req: &[u8; 8]) -> Result<[u8; 8], Abort> {
        let Transfer::Upload {
            mux,
            buf,
            len,
            pos,
            toggle,
        } = self.transfer
        else {
            return Err(Abort::COMMAND);
        };
        let t = req[0] & 0x10 != 0;
        if t != toggle {
            return Err(Abort::TOGGLE);
        }
        let n = len.saturating_sub(pos).min(7);
        let end = pos.saturating_add(n);
        let last = end >= len;
        let mut resp = [0u8; 8];
        resp[0] = (u8::from(t) << 4) | ((7u8.wrapping_sub(n as u8)) << 1) | u8::from(last);
        for (d, s) in resp.iter_mut().skip(1).zip(buf.iter().skip(pos).take(n)) {
            *d = *s;
        }
        self.transfer = if last {
            Transfer::Idle
        } else {
            Transfer::Upload {
                mux,
                buf,
                len,
                pos: end,
                toggle: !toggle,
            }
        };
        Ok(resp)
    }
}

/// A client's expedited upload (read) request.
pub fn read_request(index: u16, sub: u8) -> [u8; 8] {
    let i = index.to_le_bytes();
    [0x40, i[0], i[1], sub, 0, 0, 0, 0]
}

/// A client's expedited download (write) request of 1-4 bytes; `None` for another length.
pub fn write_request(index: u16, sub: u8, data: &[u8]) -> Option<[u8; 8]> {
    let n = data.len();
    if !(1..=4).contains(&n) {
        return None;
    }
    let i = index.to_le_bytes();
    let mut r = [
        0x23 | (4u8.wrapping_sub(n as u8) << 2),
        i[0],
        i[1],
        sub,
        0,
        0,
        0,
        0,
    ];
    r.get_mut(4..4usize.wrapping_add(n))?.copy_from_slice(data);
    Some(r)
}

/// What a server's response says, as a client reads it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reply {
    /// An expedited upload: up to 4 bytes (little-endian in a `u32`) and their number.
    Value(u32, usize),
    /// A segmented upload begins: its size.
    Segmented(u32),
    /// A download was accepted.
    Written,
    /// The transfer was aborted.
    Aborted(Abort),
    /// Anything else (segments).
    Other,
}

/// Read a server's response (the payload of a frame on 0x580 + node).
pub fn reply(payload: &[u8]) -> Reply {
    let Ok(r) = <[u8; 8]>::try_from(payload) else {
        return Reply::Other;
    };
    let word = u32::from_le_bytes([r[4], r[5], r[6], r[7]]);
    match r[0] {
        0x80 => Reply::Aborted(Abort(word)),
        0x60 => Reply::Written,
        0x41 => Reply::Segmented(word),
        b if b & 0xE3 == 0x43 => {
            let n = 4usize.saturating_sub(usize::from((b >> 2) & 3));
            // the n bytes the server filled (n = 0 keeps none)
            let mask = u32::MAX
                .checked_shr(32u32.saturating_sub(8u32.saturating_mul(n as u32)))
                .unwrap_or(0);
            Reply::Value(word & mask, n)
        }
        _ => Reply::Other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two entries: 0x2000:0 a u32 (rw), 0x2001:0 a 20-byte string (ro).
    struct Two {
        value: u32,
    }
    const TEXT: &[u8] = b"twenty bytes of text";

    impl Objects for Two {
        fn upload(&mut self, index: u16, sub: u8, buf: &mut [u8; MAX]) -> Result<usize, Abort> {
            match (index, sub) {
                (0x2000, 0) => {
                    buf[..4].copy_from_slice(&self.value.to_le_bytes());
                    Ok(4)
                }
                (0x2001, 0) => {
                    buf[..TEXT.len()].copy_from_slice(TEXT);
                    Ok(TEXT.len())
                }
                (0x2000 | 0x2001, _) => Err(Abort::NO_SUBINDEX),
                _ => Err(Abort::NO_OBJECT),
            }
        }
        fn download(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), Abort> {
            match (index, sub) {
                (0x2000, 0) => {
                    let d: [u8; 4] = data.try_into().map_err(|_| Abort::LENGTH)?;
                    self.value = u32::from_le_bytes(d);
                    Ok(())
                }
                (0x2001, 0) => Err(Abort::READ_ONLY),
                _ => Err(Abort::NO_OBJECT),
            }
        }
    }

    fn abort_code(r: [u8; 8]) -> Option<u32> {
        (r[0] == 0x80).then(|| u32::from_le_bytes([r[4], r[5], r[6], r[7]]))
    }

    #[test]
    fn when_a_value_is_written_and_read_expedited_expect_it_back() {
        let (mut s, mut od) = (Server::new(), Two { value: 0 });
        let r = s
            .on_request(&[0x23, 0x00, 0x20, 0, 1, 2, 3, 4], &mut od)
            .unwrap();
        assert_eq!(r, [0x60, 0x00, 0x20, 0, 0, 0, 0, 0]);
        assert_eq!(od.value, 0x0403_0201);
        let r = s
            .on_request(&[0x40, 0x00, 0x20, 0, 0, 0, 0, 0], &mut od)
            .unwrap();
        assert_eq!(r, [0x43, 0x00, 0x20, 0, 1, 2, 3, 4]);
        // two bytes for a four-byte entry: a length mismatch
        let r = s
            .on_request(&[0x2B, 0x00, 0x20, 0, 1, 2, 0, 0], &mut od)
            .unwrap();
        assert_eq!(abort_code(r), Some(Abort::LENGTH.0));
        assert_eq!(r[1..4], [0x00, 0x20, 0]);
    }

    #[test]
    fn when_a_string_is_read_segmented_expect_it_in_toggled_segments() {
        let (mut s, mut od) = (Server::new(), Two { value: 0 });
        let r = s
            .on_request(&[0x40, 0x01, 0x20, 0, 0, 0, 0, 0], &mut od)
            .unwrap();
        assert_eq!(r[0], 0x41);
        assert_eq!(u32::from_le_bytes([r[4], r[5], r[6], r[7]]), 20);
        let (mut got, mut n_got) = ([0u8; MAX], 0usize);
        let mut toggle = 0u8;
        loop {
            let r = s
                .on_request(&[0x60 | toggle << 4, 0, 0, 0, 0, 0, 0, 0], &mut od)
                .unwrap();
            assert_eq!(r[0] & 0x10, toggle << 4);
            let n = 7 - usize::from((r[0] >> 1) & 7);
            got[n_got..n_got + n].copy_from_slice(&r[1..1 + n]);
            n_got += n;
            toggle ^= 1;
            if r[0] & 1 == 1 {
                break;
            }
        }
        assert_eq!(&got[..n_got], TEXT);
        assert!(!s.busy());
        // a segment request with no transfer under way
        let r = s.on_request(&[0x60, 0, 0, 0, 0, 0, 0, 0], &mut od).unwrap();
        assert_eq!(abort_code(r), Some(Abort::COMMAND.0));
    }

    #[test]
    fn when_a_value_is_written_segmented_expect_it_stored_and_a_wrong_toggle_aborted() {
        let (mut s, mut od) = (Server::new(), Two { value: 0 });
        let r = s
            .on_request(&[0x21, 0x00, 0x20, 0, 4, 0, 0, 0], &mut od)
            .unwrap();
        assert_eq!(r[0], 0x60);
        // one last segment of 4 bytes: n = 3 unused
        let r = s
            .on_request(&[(3 << 1) | 1, 9, 8, 7, 6, 0, 0, 0], &mut od)
            .unwrap();
        assert_eq!(r[0], 0x20);
        assert_eq!(od.value, u32::from_le_bytes([9, 8, 7, 6]));
        // a wrong toggle
        s.on_request(&[0x21, 0x00, 0x20, 0, 4, 0, 0, 0], &mut od)
            .unwrap();
        let r = s
            .on_request(&[0x10 | 3 << 1 | 1, 1, 1, 1, 1, 0, 0, 0], &mut od)
            .unwrap();
        assert_eq!(abort_code(r), Some(Abort::TOGGLE.0));
        assert_eq!(
            r[1..4],
            [0x00, 0x20, 0],
            "the abort names the transfer's object"
        );
        assert!(!s.busy());
        // a declared size that the segments do not meet
        s.on_request(&[0x21, 0x00, 0x20, 0, 4, 0, 0, 0], &mut od)
            .unwrap();
        let r = s
            .on_request(&[(5 << 1) | 1, 1, 1, 0, 0, 0, 0, 0], &mut od)
            .unwrap();
        assert_eq!(abort_code(r), Some(Abort::LENGTH.0));
    }

    #[test]
    fn when_requests_are_wrong_expect_their_abort_codes_and_a_client_abort_unanswered() {
        let (mut s, mut od) = (Server::new(), Two { value: 0 });
        let cases: [(&[u8], Abort); 5] = [
            (&[0x40, 0x34, 0x12, 0, 0, 0, 0, 0], Abort::NO_OBJECT),
            (&[0x40, 0x00, 0x20, 7, 0, 0, 0, 0], Abort::NO_SUBINDEX),
            (&[0x2F, 0x01, 0x20, 0, 1, 0, 0, 0], Abort::READ_ONLY),
            (&[0xC0, 0x00, 0x20, 0, 0, 0, 0, 0], Abort::COMMAND),
            (&[0x40, 0x00, 0x20], Abort::COMMAND),
        ];
        for (req, want) in cases {
            let r = s.on_request(req, &mut od).unwrap();
            assert_eq!(abort_code(r), Some(want.0), "{req:02X?}");
        }
        s.on_request(&[0x40, 0x01, 0x20, 0, 0, 0, 0, 0], &mut od)
            .unwrap();
        assert!(s.busy());
        assert_eq!(
            s.on_request(&[0x80, 0x01, 0x20, 0, 0, 0, 0, 0], &mut od),
            None
        );
        assert!(!s.busy());
    }

    #[test]
    fn when_any_bytes_arrive_expect_no_panic() {
        let (mut s, mut od) = (Server::new(), Two { value: 0 });
        let mut x = 0x1234_5678_9ABC_DEF0u64;
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let b = x.to_le_bytes();
            let n = (x >> 60) as usize % 9;
            let n = if x & 1 == 0 { 8 } else { n };
            let _ = s.on_request(&b[..n], &mut od);
        }
    }
}
