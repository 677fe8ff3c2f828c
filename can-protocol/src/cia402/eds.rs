//! The EDS file (CiA 306, electronic data sheet) of an axis node, written from [`super::od::OBJECTS`].
//! `cargo run -p can-protocol --example eds` prints it; `can-protocol/smart5-cia402.eds` is that
//! output, and a test keeps the two equal.

use super::od::{Init, Kind, OBJECTS, Object};
use core::fmt::{self, Write};

/// When the dictionary last changed (the file's creation and modification date; a fixed date keeps
/// the file the same from run to run).
pub const DATE: &str = "12-18-2026";

/// The file's name.
pub const FILE_NAME: &str = "smart5-cia402.eds";

fn object_list(w: &mut dyn Write, section: &str, pick: fn(u16) -> bool) -> fmt::Result {
    let n = OBJECTS.iter().filter(|o| pick(o.index)).count();
    writeln!(w, "[{section}]")?;
    writeln!(w, "SupportedObjects={n}")?;
    for (k, o) in OBJECTS.iter().filter(|o| pick(o.index)).enumerate() {
        writeln!(w, "{}=0x{:04X}", k.wrapping_add(1), o.index)?;
    }
    writeln!(w)
}

fn mandatory(i: u16) -> bool {
    matches!(i, 0x1000 | 0x1001 | 0x1018)
}

fn entry(w: &mut dyn Write, section: &dyn fmt::Display, o: &Object, k: usize) -> fmt::Result {
    let Some(en) = o.entries.get(k) else {
        return Ok(());
    };
    writeln!(w, "[{section}]")?;
    writeln!(w, "ParameterName={}", en.name)?;
    writeln!(w, "ObjectType=0x7")?;
    writeln!(w, "DataType=0x{:04X}", en.ty.code())?;
    writeln!(w, "AccessType={}", en.access.eds())?;
    match en.default {
        Init::Int(v) if v < 0 => writeln!(w, "DefaultValue={v}")?,
        Init::Int(v) => writeln!(w, "DefaultValue=0x{v:X}")?,
        Init::NodeId(v) => writeln!(w, "DefaultValue=$NODEID+0x{v:X}")?,
        Init::Str(s) => writeln!(w, "DefaultValue={s}")?,
        // per axis: no default in the data sheet (read it over SDO)
        Init::Axis => {}
    }
    writeln!(w, "PDOMapping={}", u8::from(en.pdo))?;
    writeln!(w)
}

struct Sub(u16, u8);
impl fmt::Display for Sub {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:04X}sub{:X}", self.0, self.1)
    }
}
struct Index(u16);
impl fmt::Display for Index {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:04X}", self.0)
    }
}

/// Write the EDS.
pub fn write(w: &mut dyn Write) -> fmt::Result {
    writeln!(w, "[FileInfo]")?;
    writeln!(w, "FileName={FILE_NAME}")?;
    writeln!(w, "FileVersion=1")?;
    writeln!(w, "FileRevision=0")?;
    writeln!(w, "EDSVersion=4.0")?;
    writeln!(
        w,
        "Description=One axis of the smart5 simulated Comau Smart5 SiX drive: CiA 402, cyclic synchronous position"
    )?;
    for k in ["Creation", "Modification"] {
        writeln!(w, "{k}Time=12:00PM")?;
        writeln!(w, "{k}Date={DATE}")?;
    }
    writeln!(w, "CreatedBy=smart5 (can-protocol/src/cia402/od.rs)")?;
    writeln!(w, "ModifiedBy=smart5")?;
    writeln!(w)?;
    writeln!(w, "[DeviceInfo]")?;
    writeln!(w, "VendorName=smart5")?;
    writeln!(w, "VendorNumber=0x{:08X}", super::od::VENDOR_ID)?;
    writeln!(w, "ProductName={}", super::od::DEVICE_NAME)?;
    writeln!(w, "ProductNumber=0x{:08X}", super::od::PRODUCT_CODE)?;
    writeln!(w, "RevisionNumber=0x{:08X}", super::od::REVISION)?;
    writeln!(w, "OrderCode=smart5-cia402")?;
    for rate in [10, 20, 50, 125, 250, 500, 800, 1000] {
        writeln!(w, "BaudRate_{rate}={}", u8::from(rate == 1000))?;
    }
    writeln!(w, "SimpleBootUpMaster=0")?;
    writeln!(w, "SimpleBootUpSlave=1")?;
    writeln!(w, "Granularity=8")?;
    writeln!(w, "DynamicChannelsSupported=0")?;
    writeln!(w, "GroupMessaging=0")?;
    writeln!(w, "NrOfRXPDO=2")?;
    writeln!(w, "NrOfTXPDO=2")?;
    writeln!(w, "LSS_Supported=0")?;
    writeln!(w)?;
    writeln!(w, "[DummyUsage]")?;
    for k in 1..=7 {
        writeln!(w, "Dummy000{k}=0")?;
    }
    writeln!(w)?;
    let comments = [
        "Positions in urad (1e-6 rad), velocities in urad/s. One node per axis: axis k is node first+k-1.",
        "0x1006, 0x1018:4 (the axis), 0x607D and 0x607F are per axis (Table I): read them over SDO.",
        "Written by `cargo run -p can-protocol --example eds` from can-protocol/src/cia402/od.rs.",
    ];
    writeln!(w, "[Comments]")?;
    writeln!(w, "Lines={}", comments.len())?;
    for (k, c) in comments.iter().enumerate() {
        writeln!(w, "Line{}={c}", k.wrapping_add(1))?;
    }
    writeln!(w)?;
    object_list(w, "MandatoryObjects", mandatory)?;
    object_list(w, "OptionalObjects", |i| {
        !mandatory(i) && !(0x2000..0x6000).contains(&i)
    })?;
    object_list(w, "ManufacturerObjects", |i| (0x2000..0x6000).contains(&i))?;
    for o in OBJECTS {
        if o.kind == Kind::Var {
            entry(w, &Index(o.index), o, 0)?;
            continue;
        }
        writeln!(w, "[{:04X}]", o.index)?;
        writeln!(w, "ParameterName={}", o.name)?;
        writeln!(w, "ObjectType=0x{:X}", o.kind.code())?;
        writeln!(w, "SubNumber={}", o.entries.len())?;
        writeln!(w)?;
        for (k, en) in o.entries.iter().enumerate() {
            entry(w, &Sub(o.index, en.sub), o, k)?;
        }
    }
    Ok(())
}
