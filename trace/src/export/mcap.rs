//! MCAP export: each protocol message on a channel of its own (`/smart5/SetpointA` ...), JSON with
//! a JSON schema, one field per DBC signal in physical units; every frame the protocol cannot
//! decode (foreign identifiers, CRC errors, error, remote and FD frames) on `/can/undecoded` with
//! its identifier, data and the reason. Log and publish times are the trace's, in ns.

use super::{
    Counts, Export, ExportError, FirstError, Kind, Value, other_reason, push_hex, signals,
};
use crate::candump::LineFrame;
use can_protocol::{Message, NodeIds};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{Seek, Write};

/// The topic of the frames that are not protocol messages.
pub const UNDECODED: &str = "/can/undecoded";

/// The topic of message `k`.
pub fn topic(k: Kind) -> String {
    format!("/smart5/{}", k.name())
}

/// The JSON schema of message `k`'s channel.
pub fn schema(k: Kind) -> serde_json::Value {
    let fields = k.fields();
    let props: serde_json::Map<String, serde_json::Value> = fields
        .iter()
        .map(|f| {
            let v = match f.value {
                Value::Integer => serde_json::json!({"type": "integer"}),
                Value::Number("") => serde_json::json!({"type": "number"}),
                Value::Number(unit) => serde_json::json!({"type": "number", "description": unit}),
            };
            (f.name.clone(), v)
        })
        .collect();
    let required: Vec<&str> = fields.iter().map(|f| f.name.as_str()).collect();
    serde_json::json!({
        "title": format!("smart5.{}", k.name()),
        "description": "smart5 protocol message, signals as named in can-protocol/smart5.dbc",
        "type": "object",
        "properties": props,
        "required": required,
        "additionalProperties": false,
    })
}

fn undecoded_schema() -> serde_json::Value {
    serde_json::json!({
        "title": "smart5.Undecoded",
        "description": "a frame of the trace that is not a smart5 protocol message",
        "type": "object",
        "properties": {
            "id": {"type": "string", "description": "identifier, hex as candump writes it"},
            "extended": {"type": "boolean"},
            "data": {"type": "string", "description": "payload, hex"},
            "reason": {"type": "string"},
        },
        "required": ["id", "extended", "data", "reason"],
        "additionalProperties": false,
    })
}

/// An MCAP file being written from a trace's frames (a [`Tap`](crate::inspect::Tap)).
pub struct McapExport<W: Write + Seek> {
    out: ::mcap::Writer<W>,
    ids: NodeIds,
    /// Per [`Kind::ALL`] and then the undecoded channel: its id once made, and its next sequence.
    channels: [Option<(u16, u32)>; 14],
    names: Vec<Vec<String>>,
    json: String,
    /// Messages written per slot (as `channels`).
    counts: [u64; 14],
    err: FirstError,
}

impl<W: Write + Seek> McapExport<W> {
    /// Start an MCAP file in `w` for a trace of a bus with node IDs `ids`; `source` (the trace's
    /// name) goes into its metadata.
    ///
    /// # Errors
    /// If the header cannot be written.
    pub fn new(w: W, ids: NodeIds, source: &str) -> Result<Self, ExportError> {
        let mut out = ::mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library(concat!("smart5 ", env!("CARGO_PKG_VERSION")))
            .create(w)?;
        out.write_metadata(&::mcap::records::Metadata {
            name: "smart5 trace".into(),
            metadata: BTreeMap::from([("source".to_string(), source.to_string())]),
        })?;
        Ok(Self {
            out,
            ids,
            channels: [None; 14],
            names: Kind::ALL
                .iter()
                .map(|k| k.fields().into_iter().map(|f| f.name).collect())
                .collect(),
            json: String::with_capacity(256),
            counts: [0; 14],
            err: FirstError::default(),
        })
    }

    /// Write the summary and the footer, and flush: messages written per topic, and the writer.
    ///
    /// # Errors
    /// The first error met writing, or finishing the file.
    pub fn finish(mut self) -> Result<(Counts, W), ExportError> {
        self.err.into_result()?;
        self.out.finish()?;
        let mut w = self.out.into_inner();
        w.flush()?;
        let counts = self
            .counts
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(slot, n)| {
                (
                    Kind::ALL
                        .get(slot)
                        .map_or(UNDECODED.to_string(), |&k| topic(k)),
                    *n,
                )
            })
            .collect();
        Ok((counts, w))
    }

    /// The channel of slot `slot` (made on its first message), and the message's sequence number.
    fn channel(&mut self, slot: usize) -> Result<(u16, u32), ExportError> {
        if let Some((id, seq)) = &mut self.channels[slot] {
            *seq = seq.wrapping_add(1);
            return Ok((*id, *seq));
        }
        let (name, topic, schema) = match Kind::ALL.get(slot) {
            Some(&k) => (format!("smart5.{}", k.name()), topic(k), schema(k)),
            None => (
                "smart5.Undecoded".to_string(),
                UNDECODED.to_string(),
                undecoded_schema(),
            ),
        };
        let sid = self
            .out
            .add_schema(&name, "jsonschema", schema.to_string().as_bytes())?;
        let id = self
            .out
            .add_channel(sid, &topic, "json", &BTreeMap::new())?;
        self.channels[slot] = Some((id, 0));
        Ok((id, 0))
    }

    fn write(&mut self, slot: usize, t_us: u64) -> Result<(), ExportError> {
        let (channel_id, sequence) = self.channel(slot)?;
        let ns = t_us.saturating_mul(1000);
        let header = ::mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: ns,
            publish_time: ns,
        };
        self.out
            .write_to_known_channel(&header, self.json.as_bytes())?;
        self.counts[slot] += 1;
        Ok(())
    }

    fn message(&mut self, t_us: u64, f: &LineFrame<'_>) -> Result<(), ExportError> {
        self.json.clear();
        let decoded = match f {
            LineFrame::Classic(raw) => Message::decode(&self.ids, raw).map_err(|e| e.to_string()),
            _ => Err(other_reason(f).to_string()),
        };
        let slot = match decoded {
            Ok((m, counter)) => {
                let s = signals(&m, counter);
                let k = s.kind.index();
                self.json.push('{');
                for (i, (name, v)) in self.names[k].iter().zip(s.values()).enumerate() {
                    if i > 0 {
                        self.json.push(',');
                    }
                    // names are ASCII identifiers; every value is finite (decoded from integers)
                    let _ = write!(self.json, "\"{name}\":{v}");
                }
                self.json.push('}');
                k
            }
            Err(reason) => {
                let mut buf = [0u8; 8];
                let (id, extended, data) = match f.any(&mut buf) {
                    Some(crate::candump::AnyFrame::Data { id, extended, data }) => {
                        (id, extended, data)
                    }
                    Some(crate::candump::AnyFrame::Remote { id, extended, .. }) => {
                        (id, extended, &[][..])
                    }
                    Some(crate::candump::AnyFrame::Error { class, data }) => {
                        (class | crate::candump::ERROR_FLAG, true, data)
                    }
                    None => match *f {
                        LineFrame::Other { id, extended, .. } => (id, extended, &[][..]),
                        LineFrame::Classic(r) => (u32::from(r.id), false, &[][..]),
                    },
                };
                let digits = if extended { 8 } else { 3 };
                let _ = write!(
                    self.json,
                    "{{\"id\":\"{id:0digits$X}\",\"extended\":{extended},\"data\":\""
                );
                push_hex(&mut self.json, data);
                self.json.push_str("\",\"reason\":");
                self.json
                    .push_str(&serde_json::Value::String(reason).to_string());
                self.json.push('}');
                Kind::ALL.len()
            }
        };
        self.write(slot, t_us)
    }
}

impl<W: Write + Seek> Export for McapExport<W> {
    fn frame_in(&mut self, t_us: u64, f: &LineFrame<'_>) -> Result<(), ExportError> {
        self.message(t_us, f)
    }

    fn first_error(&mut self) -> &mut FirstError {
        &mut self.err
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candump::{AnyFrame, push_line};
    use crate::inspect::{ReadOptions, Reader};
    use can_protocol::message::{Group, Position};

    /// A small trace: two protocol frames, a foreign one, one with a broken CRC, an error frame.
    fn trace(ids: &NodeIds) -> String {
        let q = [
            Position::from_rad(0.25).expect("q"),
            Position::from_rad(-0.5).expect("q"),
        ];
        let sp = Message::Setpoint {
            group: Group::A,
            q,
            limited: [0, 2],
        }
        .encode(ids, 4);
        let mut bad = sp;
        bad.data[2] ^= 1;
        let mut s = String::new();
        for (t, f) in [
            (1_000_000, AnyFrame::from(&sp)),
            (1_000_100, AnyFrame::from(&bad)),
            (
                1_000_200,
                AnyFrame::Data {
                    id: 0x7F5,
                    extended: false,
                    data: &[0xA5; 8],
                },
            ),
            (
                1_000_300,
                AnyFrame::Error {
                    class: 4,
                    data: &[0, 4, 0, 0, 0, 0, 0, 0],
                },
            ),
            (1_001_000, AnyFrame::from(&sp)),
        ] {
            push_line(&mut s, t, "vcan0", f);
            s.push('\n');
        }
        s
    }

    #[test]
    fn every_frame_becomes_one_message_on_its_channel_with_the_trace_time() {
        let ids = NodeIds::default();
        let text = trace(&ids);
        let ex = McapExport::new(std::io::Cursor::new(Vec::new()), ids, "t.log").expect("start");
        let mut r = Reader::with_tap(text.as_bytes(), ReadOptions::new(&ids, 0.003), ex);
        while r.next_row().expect("read").is_some() {}
        let (counts, sink) = r.into_tap().finish().expect("finish");
        let sink = sink.into_inner();
        assert_eq!(counts.get("/smart5/SetpointA"), Some(&2));
        assert_eq!(counts.get(UNDECODED), Some(&3));
        // read back with the mcap crate's own reader
        let msgs: Vec<_> = ::mcap::MessageStream::new(&sink)
            .expect("an MCAP file")
            .collect::<Result<_, _>>()
            .expect("every message reads");
        assert_eq!(msgs.len(), 5);
        let json = |i: usize| -> serde_json::Value {
            serde_json::from_slice(&msgs[i].data).expect("JSON")
        };
        assert_eq!(msgs[0].channel.topic, "/smart5/SetpointA");
        assert_eq!(msgs[0].log_time, 1_000_000_000);
        assert_eq!(
            json(0),
            serde_json::json!({"SetpointACounter": 4, "Axis1Limit": 0, "Axis2Limit": 2,
                               "Axis1Target": 0.25, "Axis2Target": -0.5})
        );
        assert_eq!(msgs[1].channel.topic, UNDECODED);
        assert_eq!(json(1)["reason"], "frame 0x182: E2E CRC mismatch");
        assert_eq!(json(2)["id"], "7F5");
        assert_eq!(json(2)["data"], "A5A5A5A5A5A5A5A5");
        assert_eq!(json(3)["reason"], "error frame");
        assert_eq!(json(3)["id"], "20000004");
        assert_eq!((msgs[4].sequence, msgs[4].log_time), (1, 1_001_000_000));
        let schema = msgs[0].channel.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let s: serde_json::Value = serde_json::from_slice(&schema.data).expect("schema JSON");
        assert_eq!(s["properties"]["Axis1Target"]["description"], "rad");
    }

    proptest::proptest! {
        #[test]
        fn any_bytes_export_to_a_readable_mcap_and_asc_without_panicking(
            lines in proptest::collection::vec(
                proptest::prop_oneof![
                    "\\([0-9]{1,3}\\.[0-9]{6}\\) vcan0 [0-9A-F]{3}#[0-9A-F]{0,18}",
                    "\\([0-9]{1,3}\\.[0-9]{6}\\) vcan0 [0-9A-F]{8}#(R[0-9]?|[0-9A-F]{0,18}|#1[0-9A-F]{0,8})",
                    "\\PC{0,40}",
                ],
                0..40,
            )
        ) {
            let text = lines.join("\n");
            let ids = NodeIds::default();
            let opts = ReadOptions::new(&ids, 0.003);
            let ex = McapExport::new(std::io::Cursor::new(Vec::new()), ids, "p").expect("start");
            let mut r = Reader::with_tap(text.as_bytes(), opts, ex);
            while r.next_row().expect("read").is_some() {}
            let frames = r.stats().frames;
            let (counts, w) = r.into_tap().finish().expect("finish");
            let bytes = w.into_inner();
            let n = ::mcap::MessageStream::new(&bytes).expect("MCAP").count() as u64;
            proptest::prop_assert_eq!(n, frames);
            proptest::prop_assert_eq!(counts.values().sum::<u64>(), frames);
            let ex = crate::export::asc::AscExport::new(Vec::new(), "p");
            let mut r = Reader::with_tap(text.as_bytes(), opts, ex);
            while r.next_row().expect("read").is_some() {}
            r.into_tap().finish().expect("finish");
        }
    }
}
