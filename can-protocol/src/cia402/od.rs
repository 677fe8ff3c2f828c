//! The object dictionary of one axis node: every object, its type, access and default. The EDS file
//! ([`super::eds`]) and the drive's [`Store`] are both made from [`OBJECTS`].
//!
//! Units: positions in µrad (1 increment = 1e-6 rad, so ±2147 rad fit), velocities in µrad/s, times
//! as CiA 301 states them per object. Objects marked [`Init::Axis`] have values per axis (Table I,
//! set by the drive); the EDS gives them no default.

use super::sdo::Abort;

/// A CiA 301 data type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DataType {
    /// UNSIGNED8.
    U8,
    /// UNSIGNED16.
    U16,
    /// UNSIGNED32.
    U32,
    /// INTEGER8.
    I8,
    /// INTEGER16.
    I16,
    /// INTEGER32.
    I32,
    /// VISIBLE_STRING (constant here).
    Str,
}

impl DataType {
    /// Its CiA 301 index (the EDS's `DataType`).
    pub const fn code(self) -> u16 {
        match self {
            DataType::I8 => 0x0002,
            DataType::I16 => 0x0003,
            DataType::I32 => 0x0004,
            DataType::U8 => 0x0005,
            DataType::U16 => 0x0006,
            DataType::U32 => 0x0007,
            DataType::Str => 0x0009,
        }
    }
    /// Size in bytes (0: variable, a string).
    pub const fn bytes(self) -> usize {
        match self {
            DataType::U8 | DataType::I8 => 1,
            DataType::U16 | DataType::I16 => 2,
            DataType::U32 | DataType::I32 => 4,
            DataType::Str => 0,
        }
    }
    /// A raw value (the low `bytes()` bytes of `raw`, little-endian) as a signed or unsigned number.
    pub const fn value(self, raw: u32) -> i64 {
        match self {
            DataType::I8 => raw as u8 as i8 as i64,
            DataType::I16 => raw as u16 as i16 as i64,
            DataType::I32 => raw as i32 as i64,
            DataType::U8 => raw as u8 as i64,
            DataType::U16 => raw as u16 as i64,
            DataType::U32 | DataType::Str => raw as i64,
        }
    }
}

/// Who may read and write an object, and over which PDO direction it may be mapped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Read only (may change: mapped to TPDOs if mappable).
    Ro,
    /// Read and write.
    Rw,
    /// Read and write; mapped to RPDOs if mappable (the master's outputs).
    Rww,
    /// Constant.
    Const,
}

impl Access {
    /// The EDS's `AccessType`.
    pub const fn eds(self) -> &'static str {
        match self {
            Access::Ro => "ro",
            Access::Rw => "rw",
            Access::Rww => "rww",
            Access::Const => "const",
        }
    }
    /// Writable over SDO.
    pub const fn writable(self) -> bool {
        matches!(self, Access::Rw | Access::Rww)
    }
}

/// An entry's default.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Init {
    /// A number.
    Int(i64),
    /// The node ID plus this (COB-IDs): `$NODEID+0x180` in the EDS; bit 31 (PDO not valid) kept.
    NodeId(u32),
    /// A per-axis value the drive sets (Table I).
    Axis,
    /// A constant string.
    Str(&'static str),
}

/// One entry (a variable, or a record's sub-index).
#[derive(Clone, Copy, Debug)]
pub struct Entry {
    /// Sub-index.
    pub sub: u8,
    /// Name (the EDS's `ParameterName`).
    pub name: &'static str,
    /// Type.
    pub ty: DataType,
    /// Access.
    pub access: Access,
    /// Default.
    pub default: Init,
    /// May be mapped to a PDO (the direction follows the access: `Rww` to RPDOs, `Ro` to TPDOs).
    pub pdo: bool,
}

/// An object's kind (the EDS's `ObjectType`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// VAR (0x7).
    Var,
    /// ARRAY (0x8): sub 0 is the count, the rest share one type.
    Array,
    /// RECORD (0x9).
    Record,
}

impl Kind {
    /// The EDS's `ObjectType`.
    pub const fn code(self) -> u8 {
        match self {
            Kind::Var => 0x7,
            Kind::Array => 0x8,
            Kind::Record => 0x9,
        }
    }
}

/// One object.
#[derive(Clone, Copy, Debug)]
pub struct Object {
    /// Index.
    pub index: u16,
    /// Name.
    pub name: &'static str,
    /// Kind.
    pub kind: Kind,
    /// Its entries (a VAR has one, sub-index 0).
    pub entries: &'static [Entry],
}

const fn e(
    sub: u8,
    name: &'static str,
    ty: DataType,
    access: Access,
    default: Init,
    pdo: bool,
) -> Entry {
    Entry {
        sub,
        name,
        ty,
        access,
        default,
        pdo,
    }
}

use Access::{Const, Ro, Rw, Rww};
use DataType::{I8, I32, Str, U8, U16, U32};
use Init::{Axis, Int, NodeId};

/// COB-ID bit 31: the PDO is not valid (disabled).
pub const PDO_OFF: u32 = 0x8000_0000;

/// Device type (0x1000): CiA 402 (0x0192), servo drive (0x02 in bits 16-23).
pub const DEVICE_TYPE: u32 = 0x0002_0192;
/// Identity (0x1018): vendor ID. 0 is no CiA-assigned vendor: this is a simulation, not a product.
pub const VENDOR_ID: u32 = 0;
/// Identity: product code ("S5" and 402).
pub const PRODUCT_CODE: u32 = 0x5335_0402;
/// Identity: revision (major.minor in the high and low 16 bits).
pub const REVISION: u32 = 0x0001_0000;
/// Manufacturer device name (0x1008).
pub const DEVICE_NAME: &str = "smart5 simulated Comau Smart5 SiX axis";
/// Manufacturer software version (0x100A).
pub const SOFTWARE_VERSION: &str = env!("CARGO_PKG_VERSION");

macro_rules! var {
    ($index:expr, $name:expr, $ty:expr, $acc:expr, $def:expr, $pdo:expr) => {
        Object {
            index: $index,
            name: $name,
            kind: Kind::Var,
            entries: &[Entry {
                sub: 0,
                name: $name,
                ty: $ty,
                access: $acc,
                default: $def,
                pdo: $pdo,
            }],
        }
    };
}

#[allow(clippy::indexing_slicing)] // evaluated at compile time: a bad index fails the build
const fn mapping(sub: u8, default: u32) -> Entry {
    e(
        sub,
        MAP_NAMES[sub as usize],
        U32,
        Rw,
        Int(default as i64),
        false,
    )
}

const MAP_NAMES: [&str; 9] = [
    "Number of mapped objects",
    "Mapped object 1",
    "Mapped object 2",
    "Mapped object 3",
    "Mapped object 4",
    "Mapped object 5",
    "Mapped object 6",
    "Mapped object 7",
    "Mapped object 8",
];

/// A mapping entry's value: index, sub-index, length in bits.
pub const fn map_entry(index: u16, sub: u8, bits: u8) -> u32 {
    (index as u32) << 16 | (sub as u32) << 8 | bits as u32
}

const fn map_object(index: u16, name: &'static str, entries: &'static [Entry; 9]) -> Object {
    Object {
        index,
        name,
        kind: Kind::Record,
        entries,
    }
}

/// The default mappings (CiA 402's usual CSP set): RPDO1 = controlword + target position, TPDO1 =
/// statusword + position actual value.
const RPDO1_MAP: [Entry; 9] = map_entries(2, map_entry(0x6040, 0, 16), map_entry(0x607A, 0, 32));
const TPDO1_MAP: [Entry; 9] = map_entries(2, map_entry(0x6041, 0, 16), map_entry(0x6064, 0, 32));
const MAP_EMPTY: [Entry; 9] = map_entries(0, 0, 0);

const fn map_entries(n: u8, first: u32, second: u32) -> [Entry; 9] {
    let mut m = [
        mapping(0, n as u32),
        mapping(1, first),
        mapping(2, second),
        mapping(3, 0),
        mapping(4, 0),
        mapping(5, 0),
        mapping(6, 0),
        mapping(7, 0),
        mapping(8, 0),
    ];
    m[0].ty = U8;
    m
}

const fn comm(cob: u32) -> [Entry; 3] {
    [
        e(0, "Highest sub-index supported", U8, Const, Int(2), false),
        e(1, "COB-ID", U32, Rw, NodeId(cob), false),
        // 1: synchronous, every SYNC (RPDO: takes effect at the next SYNC; TPDO: sent on every SYNC)
        e(2, "Transmission type", U8, Rw, Int(1), false),
    ]
}
const RPDO1_COMM: [Entry; 3] = comm(0x200);
const RPDO2_COMM: [Entry; 3] = comm(0x300 | PDO_OFF);
const TPDO1_COMM: [Entry; 3] = comm(0x180);
const TPDO2_COMM: [Entry; 3] = comm(0x280 | PDO_OFF);

/// Every object of an axis node, by index.
pub const OBJECTS: &[Object] = &[
    var!(
        0x1000,
        "Device type",
        U32,
        Ro,
        Int(DEVICE_TYPE as i64),
        false
    ),
    var!(0x1001, "Error register", U8, Ro, Int(0), true),
    var!(0x1005, "COB-ID SYNC", U32, Rw, Int(0x80), false),
    // µs; the drive's CSP period (its servo integrates one period per SYNC)
    var!(0x1006, "Communication cycle period", U32, Rw, Axis, false),
    var!(
        0x1008,
        "Manufacturer device name",
        Str,
        Const,
        Init::Str(DEVICE_NAME),
        false
    ),
    var!(
        0x1009,
        "Manufacturer hardware version",
        Str,
        Const,
        Init::Str("simulation"),
        false
    ),
    var!(
        0x100A,
        "Manufacturer software version",
        Str,
        Const,
        Init::Str(SOFTWARE_VERSION),
        false
    ),
    var!(0x1014, "COB-ID EMCY", U32, Ro, NodeId(0x80), false),
    // ms
    var!(0x1017, "Producer heartbeat time", U16, Rw, Int(100), false),
    Object {
        index: 0x1018,
        name: "Identity object",
        kind: Kind::Record,
        entries: &[
            e(0, "Highest sub-index supported", U8, Const, Int(4), false),
            e(1, "Vendor-ID", U32, Ro, Int(VENDOR_ID as i64), false),
            e(2, "Product code", U32, Ro, Int(PRODUCT_CODE as i64), false),
            e(3, "Revision number", U32, Ro, Int(REVISION as i64), false),
            // the axis number, 1-6
            e(4, "Serial number", U32, Ro, Axis, false),
        ],
    },
    Object {
        index: 0x1400,
        name: "RPDO1 communication parameter",
        kind: Kind::Record,
        entries: &RPDO1_COMM,
    },
    Object {
        index: 0x1401,
        name: "RPDO2 communication parameter",
        kind: Kind::Record,
        entries: &RPDO2_COMM,
    },
    map_object(0x1600, "RPDO1 mapping parameter", &RPDO1_MAP),
    map_object(0x1601, "RPDO2 mapping parameter", &MAP_EMPTY),
    Object {
        index: 0x1800,
        name: "TPDO1 communication parameter",
        kind: Kind::Record,
        entries: &TPDO1_COMM,
    },
    Object {
        index: 0x1801,
        name: "TPDO2 communication parameter",
        kind: Kind::Record,
        entries: &TPDO2_COMM,
    },
    map_object(0x1A00, "TPDO1 mapping parameter", &TPDO1_MAP),
    map_object(0x1A01, "TPDO2 mapping parameter", &MAP_EMPTY),
    // ms without a SYNC, in Operation enabled, before the drive faults (manufacturer-specific)
    var!(0x2000, "SYNC loss timeout", U16, Rw, Int(100), false),
    var!(0x603F, "Error code", U16, Ro, Int(0), true),
    var!(0x6040, "Controlword", U16, Rww, Int(0), true),
    var!(0x6041, "Statusword", U16, Ro, Int(0), true),
    var!(
        0x6060,
        "Modes of operation",
        I8,
        Rww,
        Int(MODE_CSP as i64),
        true
    ),
    var!(
        0x6061,
        "Modes of operation display",
        I8,
        Ro,
        Int(MODE_CSP as i64),
        true
    ),
    var!(0x6062, "Position demand value", I32, Ro, Int(0), true),
    var!(0x6064, "Position actual value", I32, Ro, Int(0), true),
    // µrad
    var!(
        0x6065,
        "Following error window",
        U32,
        Rw,
        Int(100_000),
        false
    ),
    var!(0x606C, "Velocity actual value", I32, Ro, Int(0), true),
    var!(0x607A, "Target position", I32, Rww, Int(0), true),
    Object {
        index: 0x607D,
        name: "Software position limit",
        kind: Kind::Array,
        entries: &[
            e(0, "Highest sub-index supported", U8, Const, Int(2), false),
            e(1, "Min position limit", I32, Ro, Axis, false),
            e(2, "Max position limit", I32, Ro, Axis, false),
        ],
    },
    // µrad/s; at most Table I's speed
    var!(0x607F, "Max profile velocity", U32, Rw, Axis, false),
    var!(
        0x60F4,
        "Following error actual value",
        I32,
        Ro,
        Int(0),
        true
    ),
    var!(
        0x6502,
        "Supported drive modes",
        U32,
        Ro,
        Int(SUPPORTED_MODES as i64),
        false
    ),
];

use super::{MODE_CSP, SUPPORTED_MODES};

/// Bytes a PDO carries with its default mapping (`map` = 0x1600.. or 0x1A00..); 0 for no such
/// mapping object.
pub fn default_pdo_bytes(map: u16) -> u32 {
    let Some(o) = OBJECTS.iter().find(|o| o.index == map) else {
        return 0;
    };
    let n = match o.entries.first().map(|e| e.default) {
        Some(Init::Int(n)) => n as usize,
        _ => 0,
    };
    o.entries
        .iter()
        .skip(1)
        .take(n)
        .map(|e| match e.default {
            Init::Int(v) => (v as u32 & 0xFF) / 8,
            _ => 0,
        })
        .fold(0u32, u32::saturating_add)
}

/// Number of entries over every object: the size of a [`Store`].
#[allow(clippy::indexing_slicing, clippy::arithmetic_side_effects)] // evaluated at compile time
pub const SLOTS: usize = {
    let mut n = 0usize;
    let mut i = 0usize;
    while i < OBJECTS.len() {
        n += OBJECTS[i].entries.len();
        i += 1;
    }
    n
};

/// Where an entry is: its slot in a [`Store`], and its description.
pub fn locate(index: u16, sub: u8) -> Result<(usize, &'static Entry), Abort> {
    let mut slot = 0usize;
    for o in OBJECTS {
        if o.index == index {
            for (k, en) in o.entries.iter().enumerate() {
                if en.sub == sub {
                    return Ok((slot.wrapping_add(k), en));
                }
            }
            return Err(Abort::NO_SUBINDEX);
        }
        slot = slot.wrapping_add(o.entries.len());
    }
    Err(Abort::NO_OBJECT)
}

/// The numeric values of one node's entries, raw (little-endian bits of the entry's type; strings
/// have no value here). No checks: the drive writes what it computes; [`super::sdo`] checks what a
/// master writes.
#[derive(Clone, Debug)]
pub struct Store {
    values: [u32; SLOTS],
}

impl Store {
    /// Every entry at its default; `node` resolves `$NODEID`, per-axis entries start at 0.
    pub fn new(node: u8) -> Self {
        let mut s = Self { values: [0; SLOTS] };
        s.reset(node, 0x0000, 0xFFFF);
        s
    }

    /// Reset the entries with indices in `from..=to` to their defaults (reset communication: the
    /// 0x1000-0x1FFF ones). Per-axis entries are left as they are.
    pub fn reset(&mut self, node: u8, from: u16, to: u16) {
        let mut slot = 0usize;
        for o in OBJECTS {
            for en in o.entries {
                if (from..=to).contains(&o.index)
                    && let Some(v) = self.values.get_mut(slot)
                {
                    match en.default {
                        Init::Int(x) => *v = x as u32,
                        Init::NodeId(x) => *v = x.wrapping_add(u32::from(node)),
                        Init::Axis | Init::Str(_) => {}
                    }
                }
                slot = slot.wrapping_add(1);
            }
        }
    }

    /// An entry's raw value; `None` if it does not exist.
    pub fn get(&self, index: u16, sub: u8) -> Option<u32> {
        let (slot, _) = locate(index, sub).ok()?;
        self.values.get(slot).copied()
    }

    /// An entry's value as a number of its type.
    pub fn value(&self, index: u16, sub: u8) -> Option<i64> {
        let (slot, en) = locate(index, sub).ok()?;
        Some(en.ty.value(*self.values.get(slot)?))
    }

    /// Set an entry's raw value (no access check); `false` if it does not exist.
    pub fn set(&mut self, index: u16, sub: u8, raw: u32) -> bool {
        match locate(index, sub)
            .ok()
            .and_then(|(slot, _)| self.values.get_mut(slot))
        {
            Some(v) => {
                *v = raw;
                true
            }
            None => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_the_dictionary_is_listed_expect_sorted_unique_indices_and_consistent_entries() {
        for w in OBJECTS.windows(2) {
            assert!(
                w[0].index < w[1].index,
                "0x{:04X} then 0x{:04X}",
                w[0].index,
                w[1].index
            );
        }
        for o in OBJECTS {
            assert!(!o.entries.is_empty(), "0x{:04X}", o.index);
            for (k, en) in o.entries.iter().enumerate() {
                if o.kind == Kind::Var {
                    assert_eq!(en.sub, 0);
                } else if k == 0 {
                    assert_eq!((en.sub, en.ty), (0, DataType::U8), "0x{:04X}", o.index);
                }
                if en.pdo {
                    assert!(
                        matches!(en.access, Access::Ro | Access::Rww),
                        "0x{:04X}",
                        o.index
                    );
                }
            }
        }
        let (slot, en) = locate(0x6041, 0).expect("statusword");
        assert_eq!(en.ty, DataType::U16);
        assert!(slot < SLOTS);
        assert_eq!(locate(0x6041, 1).err(), Some(Abort::NO_SUBINDEX));
        assert_eq!(locate(0x1234, 0).err(), Some(Abort::NO_OBJECT));
    }

    #[test]
    fn when_a_store_is_made_expect_the_defaults_with_the_node_id_resolved() {
        let mut s = Store::new(5);
        assert_eq!(s.get(0x1800, 1), Some(0x185));
        assert_eq!(s.get(0x1801, 1), Some(0x8000_0285));
        assert_eq!(s.get(0x1A00, 0), Some(2));
        assert_eq!(s.get(0x1A00, 2), Some(0x6064_0020));
        assert_eq!(s.get(0x1000, 0), Some(DEVICE_TYPE));
        assert!(s.set(0x607A, 0, (-5i32) as u32));
        assert_eq!(s.value(0x607A, 0), Some(-5));
        assert!(s.set(0x1800, 1, 0x8000_0185));
        s.reset(5, 0x1000, 0x1FFF);
        assert_eq!(s.get(0x1800, 1), Some(0x185));
        assert_eq!(
            s.value(0x607A, 0),
            Some(-5),
            "profile objects survive a communication reset"
        );
        // controlword + target position; statusword + position actual
        assert_eq!(
            [default_pdo_bytes(0x1600), default_pdo_bytes(0x1A00)],
            [6, 6]
        );
        assert_eq!(default_pdo_bytes(0x1601), 0);
    }
}
