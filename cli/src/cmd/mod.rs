//! The subcommands of `smart5`.

pub mod experiment;
pub mod learn;
pub mod model;
pub mod run;
pub mod trace;

use host_sim::config::Settings;
use std::path::PathBuf;

/// Options every bus-facing command shares; they override the configuration file.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct BusArgs {
    /// TOML configuration file (`smart5 config` prints the defaults).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// SocketCAN interface (vcan0, can0, ...) [config bus.iface; default vcan0].
    #[arg(long)]
    pub iface: Option<String>,
    /// Lockstep: one period per complete setpoint set, deterministic [config bus.lockstep].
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
        s.validate("command line")
            .map_err(crate::fail::Fail::input)?;
        Ok(s)
    }
}

/// Format six values.
pub fn fmt6(v: &[f64; 6]) -> String {
    v.iter()
        .map(|x| format!("{x:+.5}"))
        .collect::<Vec<_>>()
        .join(" ")
}
