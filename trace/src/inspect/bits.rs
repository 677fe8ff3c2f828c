//! Counting the bits a trace's frames took on the wire, on a second thread, in batches.

/// Frames per batch handed to the bit-counting thread.
pub(super) const BIT_BATCH: usize = 8192;

/// Counts the frames' bits on the wire on a second thread (the count is a third of a summary's
/// work and needs nothing else), in batches of [`BIT_BATCH`] through a channel two batches deep,
/// so memory stays bounded. Counts inline if no thread can be started.
pub(super) struct BitCounter {
    batch: Vec<can_protocol::RawFrame>,
    tx: Option<std::sync::mpsc::SyncSender<Vec<can_protocol::RawFrame>>>,
    worker: Option<std::thread::JoinHandle<u64>>,
    inline: u64,
}

impl BitCounter {
    pub(super) fn new(enabled: bool) -> Self {
        let mut c = Self {
            batch: Vec::new(),
            tx: None,
            worker: None,
            inline: 0,
        };
        if enabled {
            let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<can_protocol::RawFrame>>(2);
            let spawned = std::thread::Builder::new()
                .name("bit-count".into())
                .spawn(move || {
                    let mut total = 0u64;
                    for batch in rx {
                        for f in &batch {
                            total = total.saturating_add(u64::from(
                                can_protocol::budget::classic_exact_bits(f),
                            ));
                        }
                    }
                    total
                });
            if let Ok(h) = spawned {
                c.tx = Some(tx);
                c.worker = Some(h);
                c.batch.reserve(BIT_BATCH);
            }
        }
        c
    }

    pub(super) fn push(&mut self, f: &can_protocol::RawFrame) {
        let Some(tx) = &self.tx else {
            self.inline = self
                .inline
                .saturating_add(u64::from(can_protocol::budget::classic_exact_bits(f)));
            return;
        };
        self.batch.push(*f);
        if self.batch.len() >= BIT_BATCH {
            let full = std::mem::replace(&mut self.batch, Vec::with_capacity(BIT_BATCH));
            if let Err(e) = tx.send(full) {
                // the worker is gone: count this batch here
                for f in &e.0 {
                    self.inline = self
                        .inline
                        .saturating_add(u64::from(can_protocol::budget::classic_exact_bits(f)));
                }
            }
        }
    }

    /// Every frame's bits so far; ends the worker.
    pub(super) fn finish(&mut self) -> u64 {
        if let Some(tx) = self.tx.take() {
            let rest = std::mem::take(&mut self.batch);
            if let Err(e) = tx.send(rest) {
                for f in &e.0 {
                    self.inline = self
                        .inline
                        .saturating_add(u64::from(can_protocol::budget::classic_exact_bits(f)));
                }
            }
        }
        let threaded = self.worker.take().and_then(|h| h.join().ok()).unwrap_or(0);
        self.inline.saturating_add(threaded)
    }
}
