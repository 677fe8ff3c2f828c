//! The subcommands of `smart5`.

pub mod experiment;
pub mod import;
pub mod learn;
pub mod model;
pub mod run;
pub mod trace;
pub mod train;
pub mod world;

use host_sim::config::Settings;
use std::path::PathBuf;

static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// A flag Ctrl-C (SIGINT) sets, for the commands that serve until asked to end (`record`, `drive`,
/// `gateway`): they finish what they hold, write their outputs and exit as at any other end.
pub fn interrupt_flag() -> &'static std::sync::atomic::AtomicBool {
    // one handler per process; a second install fails harmlessly and the first still sets the flag
    let _ = ctrlc::set_handler(|| INTERRUPTED.store(true, std::sync::atomic::Ordering::Relaxed));
    &INTERRUPTED
}

impl From<Profile> for host_sim::config::Profile {
    fn from(p: Profile) -> Self {
        match p {
            Profile::Own => host_sim::config::Profile::Own,
            Profile::Cia402 => host_sim::config::Profile::Cia402,
        }
    }
}

/// Which protocol a drive, a controller or a trace speaks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Profile {
    /// smart5's own frames (E2E-protected setpoint and feedback groups; can-protocol/smart5.dbc).
    Own,
    /// CANopen CiA 402, cyclic synchronous position: one node per axis, SDO, PDOs, SYNC, EMCY
    /// (can-protocol/smart5-cia402.eds).
    Cia402,
}

/// `--force`, for every command that writes.
#[derive(clap::Args, Clone, Copy, Debug, Default)]
pub struct ForceArg {
    /// Replace this command's outputs of an earlier run: an existing output file, or an output
    /// folder smart5 wrote (and marked). A folder holding files smart5 did not write is never
    /// replaced.
    #[arg(long)]
    pub force: bool,
}

/// Options every bus-facing command shares; they override the configuration file.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct BusArgs {
    /// TOML configuration file (`smart5 config` prints the defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// SocketCAN interface (vcan0, can0, ...) [config bus.iface; default vcan0].
    #[arg(long)]
    pub iface: Option<String>,
    /// Lockstep: one period per complete setpoint set or command, deterministic (braking, the drive
    /// runs on its own period) [config bus.lockstep].
    #[arg(long, conflicts_with = "realtime")]
    pub lockstep: bool,
    /// Real time on the wall clock (the default unless the configuration says lockstep).
    #[arg(long)]
    pub realtime: bool,
    /// Controller node ID [config bus.controller_node; default 1].
    #[arg(long)]
    pub controller_node: Option<u8>,
    /// Drive node ID [config bus.drive_node; default 2].
    #[arg(long)]
    pub drive_node: Option<u8>,
    /// The bus's bit rate, bit/s: the control period must carry a cycle's frames at it
    /// [config bus.bitrate; default 1,000,000].
    #[arg(long)]
    pub bitrate: Option<u32>,
    /// Control period, µs [config bus.period_us; default 1000; CiA 402 needs 1570 at 1 Mbit/s].
    #[arg(long)]
    pub period_us: Option<u32>,
    /// Protocol between controller and drive: smart5's own, or CANopen CiA 402 (CSP; axis k on node
    /// drive-node + k - 1; a CANopen master such as python-canopen can drive the nodes)
    /// [config bus.profile; default own].
    #[arg(long, value_enum)]
    pub profile: Option<Profile>,
}

impl BusArgs {
    /// The configuration file (or defaults) with these options applied, checked.
    pub fn settings(&self) -> crate::fail::Result<Settings> {
        let mut s = match &self.config {
            Some(p) => Settings::load(p).map_err(crate::fail::Fail::input)?,
            None => Settings::default(),
        };
        if let Some(i) = &self.iface {
            s.bus.iface = i.clone();
        }
        if self.lockstep {
            s.bus.lockstep = true;
        }
        if self.realtime {
            s.bus.lockstep = false;
        }
        if let Some(n) = self.controller_node {
            s.bus.controller_node = n;
        }
        if let Some(n) = self.drive_node {
            s.bus.drive_node = n;
        }
        if let Some(b) = self.bitrate {
            s.bus.bitrate = b;
        }
        if let Some(p) = self.period_us {
            s.bus.period_us = p;
        }
        if let Some(p) = self.profile {
            s.bus.profile = p.into();
        }
        s.validate("command line")
            .map_err(crate::fail::Fail::input)?;
        Ok(s)
    }
}

/// A time in seconds on the command line: a finite number in 0..=1e6.
pub fn seconds(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|_| format!("'{s}' is not a number of seconds"))?;
    if v.is_finite() && (0.0..=1e6).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{s} s: must be a finite number in 0..=1e6"))
    }
}

/// A probability on the command line: a finite number in 0..=1.
pub fn probability(s: &str) -> std::result::Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("'{s}' is not a number"))?;
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{s}: a probability is in 0..=1"))
    }
}

/// A count on the command line within `lo..=hi`.
fn count_in(s: &str, lo: usize, hi: usize) -> std::result::Result<usize, String> {
    let v: usize = s
        .parse()
        .map_err(|_| format!("'{s}' is not a whole number"))?;
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v}: must be {lo}..={hi}"))
    }
}

/// Demonstrations per demonstrator: 1..=1000.
pub fn per_demonstrator(s: &str) -> std::result::Result<usize, String> {
    count_in(s, 1, 1000)
}

/// Points per demonstration after resampling: 10..=100,000.
pub fn points(s: &str) -> std::result::Result<usize, String> {
    count_in(s, 10, 100_000)
}

/// EM restarts: 1..=100.
pub fn restarts(s: &str) -> std::result::Result<usize, String> {
    count_in(s, 1, 100)
}

/// A small text file a user gives (a table, labels): read and decoded, errors as `path:line:col`.
pub fn read_text_file(path: &std::path::Path) -> crate::fail::Result<String> {
    let bytes = lfd::text::read_input(path)
        .map_err(|e| crate::fail::Fail::input(format!("{}: {e}", path.display())))?;
    lfd::text::decode(&bytes).map(str::to_owned).map_err(|e| {
        crate::fail::Fail::input(format!(
            "{}:{}:{}: {}",
            path.display(),
            e.line,
            e.column,
            e.message
        ))
    })
}

/// Paths as a user reads them: `a, b/c`.
pub fn shown_paths(paths: &[PathBuf]) -> String {
    paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Six values as the summaries print them.
pub fn fmt6(v: &[f64; 6]) -> String {
    v.iter()
        .map(|x| format!("{x:+.5}"))
        .collect::<Vec<_>>()
        .join(" ")
}
