//! Self-description of every message layout: the source of the schema hash and of the
//! Python mirror.

use std::fmt::Write as _;
use std::sync::OnceLock;

/// Bumped by hand when the meaning (not only the layout) of a field changes.
pub const SCHEMA_VERSION: u32 = 1;

/// The wire type of one field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ty {
    /// IEEE-754 double.
    F64,
    /// IEEE-754 single.
    F32,
    /// Unsigned 64-bit integer.
    U64,
    /// Unsigned 32-bit integer.
    U32,
    /// Signed 32-bit integer.
    I32,
    /// Unsigned byte.
    U8,
    /// Fixed-length array of another type.
    Array(Box<Ty>, usize),
    /// A nested struct, by its Rust name.
    Struct(&'static str),
}

impl Ty {
    /// Canonical text used in the schema hash, e.g. `[f64; 3]`.
    pub fn canonical(&self) -> String {
        match self {
            Ty::F64 => "f64".into(),
            Ty::F32 => "f32".into(),
            Ty::U64 => "u64".into(),
            Ty::U32 => "u32".into(),
            Ty::I32 => "i32".into(),
            Ty::U8 => "u8".into(),
            Ty::Array(t, n) => format!("[{}; {n}]", t.canonical()),
            Ty::Struct(s) => (*s).to_string(),
        }
    }

    /// The type of a field, read from a field accessor (used by [`describe!`](crate::describe)).
    pub fn of_field<S, T: FieldType>(_accessor: fn(&S) -> &T) -> Ty {
        T::describe()
    }

    /// Byte size of a value of a field accessor's type.
    pub fn size_of_field<S, T: FieldType>(_accessor: fn(&S) -> &T) -> usize {
        core::mem::size_of::<T>()
    }
}

/// A type that can appear as a field of a message.
pub trait FieldType {
    /// Its wire type.
    fn describe() -> Ty;
}

macro_rules! primitive {
    ($($t:ty => $v:ident),*) => {
        $(impl FieldType for $t { fn describe() -> Ty { Ty::$v } })*
    };
}
primitive!(f64 => F64, f32 => F32, u64 => U64, u32 => U32, i32 => I32, u8 => U8);

impl<T: FieldType, const N: usize> FieldType for [T; N] {
    fn describe() -> Ty {
        Ty::Array(Box::new(T::describe()), N)
    }
}

/// One field of a struct layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// Field name as in Rust.
    pub name: &'static str,
    /// Byte offset from the start of the struct.
    pub offset: usize,
    /// Byte size.
    pub size: usize,
    /// Wire type.
    pub ty: Ty,
    /// For an array of which only the first entries are in use: the `u32` field of the same
    /// struct that counts them (`robots` of `State`: `n_robots`). Not part of the schema hash:
    /// it says how to read the bytes, which it does not change.
    pub count: Option<&'static str>,
}

/// The full layout of one struct.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeLayout {
    /// Rust struct name, e.g. `State`.
    pub name: &'static str,
    /// iceoryx2 type name, e.g. `mpl::State`.
    pub type_name: &'static str,
    /// `size_of`.
    pub size: usize,
    /// `align_of`.
    pub align: usize,
    /// Fields in declaration order.
    pub fields: Vec<Field>,
}

impl TypeLayout {
    /// Names of the structs this one embeds directly (array elements included).
    pub fn nested(&self) -> Vec<&'static str> {
        fn walk(t: &Ty, out: &mut Vec<&'static str>) {
            match t {
                Ty::Struct(s) => out.push(s),
                Ty::Array(inner, _) => walk(inner, out),
                _ => {}
            }
        }
        let mut out = Vec::new();
        for f in &self.fields {
            walk(&f.ty, &mut out);
        }
        out
    }
}

/// A struct that knows its own layout.
pub trait Layout {
    /// The iceoryx2 type name (`#[type_name]`), also the key of the Python mirror.
    const TYPE_NAME: &'static str;
    /// Its layout, fields in declaration order.
    fn layout() -> TypeLayout;
}

/// Implements [`Layout`] and [`FieldType`] for a `#[repr(C)]` struct from its field list; an
/// array whose used length is a count field of the struct is written `robots[n_robots]` (the
/// count must be a `u32` field: checked at compile time).
#[macro_export]
macro_rules! describe {
    ($name:ident as $tname:literal { $($field:ident $([$count:ident])?),* $(,)? }) => {
        impl $crate::layout::Layout for $name {
            const TYPE_NAME: &'static str = $tname;
            fn layout() -> $crate::layout::TypeLayout {
                $($(
                    let _count_is_a_u32_field: fn(&$name) -> u32 = |s| s.$count;
                )?)*
                $crate::layout::TypeLayout {
                    name: stringify!($name),
                    type_name: $tname,
                    size: core::mem::size_of::<$name>(),
                    align: core::mem::align_of::<$name>(),
                    fields: vec![$(
                        $crate::layout::Field {
                            name: stringify!($field),
                            offset: core::mem::offset_of!($name, $field),
                            size: $crate::layout::Ty::size_of_field(|s: &$name| &s.$field),
                            ty: $crate::layout::Ty::of_field(|s: &$name| &s.$field),
                            count: None $(.or(Some(stringify!($count))))?,
                        }
                    ),*],
                }
            }
        }
        impl $crate::layout::FieldType for $name {
            fn describe() -> $crate::layout::Ty {
                $crate::layout::Ty::Struct(stringify!($name))
            }
        }
    };
}

/// Every struct of the schema, nested ones before the structs that embed them.
pub fn all_types() -> Vec<TypeLayout> {
    use crate::messages::*;
    vec![
        crate::Header::layout(),
        RobotState::layout(),
        Obstacle::layout(),
        Target::layout(),
        Scene::layout(),
        State::layout(),
        Plan::layout(),
        Command::layout(),
        Instruction::layout(),
        Preference::layout(),
        Truth::layout(),
        Episode::layout(),
        Health::layout(),
        Observed::layout(),
    ]
}

/// Canonical text of the whole schema: every type, size, alignment, field, offset and the
/// array limits. The schema hash is taken over this text.
pub fn canonical_text() -> String {
    let mut s = format!("mpl-schema v{SCHEMA_VERSION}\n");
    for t in all_types() {
        let _ = writeln!(
            s,
            "{} {} size={} align={}",
            t.name, t.type_name, t.size, t.align
        );
        for f in &t.fields {
            let _ = writeln!(s, "  {} @{} {}", f.name, f.offset, f.ty.canonical());
        }
    }
    s
}

/// 64-bit FNV-1a, the hash function of [`schema_hash`].
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The schema hash (16 hex digits) every service attaches to its iceoryx2 services; a process
/// built from another schema refuses to connect.
pub fn schema_hash() -> &'static str {
    static HASH: OnceLock<String> = OnceLock::new();
    HASH.get_or_init(|| format!("{:016x}", fnv1a64(canonical_text().as_bytes())))
}
