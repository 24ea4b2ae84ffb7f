//! Message types of the MPL pipeline: fixed-layout `#[repr(C)]` structs that travel through
//! iceoryx2 shared memory without serialisation.
//!
//! Every message starts with a [`Header`]; every message can [`Validate`] itself on receipt;
//! every type describes its own [`layout`] so that a schema hash ([`schema_hash`]) and the
//! Python ctypes mirror ([`python::mirror`]) are derived from one source of truth.

pub mod header;
pub mod layout;
pub mod limits;
pub mod messages;
pub mod python;
pub mod topic;
pub mod validate;

pub use header::{Header, SourceId};
pub use layout::{all_types, schema_hash, FieldType, Layout, Ty, TypeLayout, SCHEMA_VERSION};
pub use limits::*;
pub use messages::*;
pub use topic::{Topic, TOPIC_COUNT};
pub use validate::{Validate, ValidationError};

/// A type that can be sent on an MPL topic: fixed layout, self-validating, all-zero valid.
///
/// # Safety
/// Implementors must be `#[repr(C)]` plain old data for which the all-zero bit pattern is
/// a valid value (numbers and arrays of numbers only; no `bool`, enum, pointer or reference).
pub unsafe trait Message:
    iceoryx2::prelude::ZeroCopySend + Layout + Validate + Copy + core::fmt::Debug + 'static
{
    /// The message's header (tick, sequence, stamps, source).
    fn header(&self) -> &Header;
    /// Mutable access to the header, filled by the runtime on publish.
    fn header_mut(&mut self) -> &mut Header;
}

/// A message of type `T` with every byte zero, on the heap (messages reach a few hundred KiB,
/// too big for a thread's stack); the all-zero value is valid for every [`Message`].
pub fn zeroed_box<T: Message>() -> Box<T> {
    let layout = std::alloc::Layout::new::<T>();
    // SAFETY: `Message` types are non-zero-sized plain data (numbers and arrays of numbers)
    // for which all-zero is a valid value; the pointer comes from the global allocator with
    // T's layout, as `Box` requires.
    unsafe {
        let ptr = std::alloc::alloc_zeroed(layout) as *mut T;
        if ptr.is_null() {
            std::alloc::handle_alloc_error(layout);
        }
        Box::from_raw(ptr)
    }
}
