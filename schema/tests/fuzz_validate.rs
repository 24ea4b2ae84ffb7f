//! Message validation, fuzzed: any bytes a peer may put in shared memory give `Ok` or a
//! `ValidationError`, never a panic; and a `State` that validates has finite numbers in every
//! robot in use (checked here independently of `validate`).

use std::alloc::{alloc_zeroed, dealloc, Layout};

use mpl_schema::{
    Command, Episode, Health, Instruction, Message, Plan, Preference, Scene, State, Truth, Validate,
};
use proptest::prelude::*;

/// Inputs tried per message type (each a zeroed message with random edits).
const CASES: u32 = 400;

/// A zeroed `T` on the heap (messages are up to a few hundred KiB; the all-zero pattern is a
/// valid value of every `Message`).
struct Zeroed<T: Message>(*mut T);

impl<T: Message> Zeroed<T> {
    fn new() -> Self {
        // SAFETY: `Message` types are non-zero-sized plain data valid when all-zero.
        let ptr = unsafe { alloc_zeroed(Layout::new::<T>()) } as *mut T;
        assert!(!ptr.is_null(), "allocation failed");
        Self(ptr)
    }

    fn bytes(&mut self) -> &mut [u8] {
        // SAFETY: the allocation holds size_of::<T>() initialised bytes; any bit pattern is a
        // valid `T` (numbers only), so writing bytes cannot make an invalid value.
        unsafe { std::slice::from_raw_parts_mut(self.0 as *mut u8, size_of::<T>()) }
    }

    fn get(&self) -> &T {
        // SAFETY: valid, initialised, exclusively owned.
        unsafe { &*self.0 }
    }
}

impl<T: Message> Drop for Zeroed<T> {
    fn drop(&mut self) {
        // SAFETY: allocated in `new` with the same layout.
        unsafe { dealloc(self.0 as *mut u8, Layout::new::<T>()) }
    }
}

/// One edit: at a position (a fraction of the message, or within its first 512 bytes where
/// headers and counts live), write a random byte or an 8-byte special (NaN, ±inf, huge
/// counts, -1).
#[derive(Debug, Clone)]
enum Edit {
    Byte { at: f64, front: bool, value: u8 },
    Word { at: f64, front: bool, value: u64 },
}

fn edit() -> impl Strategy<Value = Edit> {
    let special = prop_oneof![
        Just(f64::NAN.to_bits()),
        Just(f64::INFINITY.to_bits()),
        Just(f64::NEG_INFINITY.to_bits()),
        Just(u64::MAX),
        Just(u32::MAX as u64),
        Just(1025),
        Just(1e300f64.to_bits()),
        any::<u64>(),
    ];
    prop_oneof![
        (0.0..1.0f64, any::<bool>(), any::<u8>()).prop_map(|(at, front, value)| Edit::Byte {
            at,
            front,
            value
        }),
        (0.0..1.0f64, any::<bool>(), special).prop_map(|(at, front, value)| Edit::Word {
            at,
            front,
            value
        }),
    ]
}

fn apply<T: Message>(edits: &[Edit]) -> Zeroed<T> {
    let mut m = Zeroed::<T>::new();
    let bytes = m.bytes();
    let len = bytes.len();
    let place = |at: f64, front: bool, width: usize| {
        let span = if front { len.min(512) } else { len };
        let pos = ((at * span as f64) as usize).min(span.saturating_sub(width));
        pos - pos % width.min(8)
    };
    for e in edits {
        match *e {
            Edit::Byte { at, front, value } => bytes[place(at, front, 1)] = value,
            Edit::Word { at, front, value } => {
                let p = place(at, front, 8);
                bytes[p..p + 8].copy_from_slice(&value.to_le_bytes());
            }
        }
    }
    m
}

macro_rules! fuzz_message {
    ($name:ident, $ty:ty) => {
        proptest! {
            #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]
            #[test]
            fn $name(edits in prop::collection::vec(edit(), 0..24)) {
                let m = apply::<$ty>(&edits);
                // Must return, whatever the bytes; the error must name the message.
                if let Err(e) = m.get().validate() {
                    prop_assert!(!e.to_string().is_empty());
                }
            }
        }
    };
}

fuzz_message!(command_validation_never_panics, Command);
fuzz_message!(episode_validation_never_panics, Episode);
fuzz_message!(health_validation_never_panics, Health);
fuzz_message!(instruction_validation_never_panics, Instruction);
fuzz_message!(plan_validation_never_panics, Plan);
fuzz_message!(preference_validation_never_panics, Preference);
fuzz_message!(scene_validation_never_panics, Scene);
fuzz_message!(truth_validation_never_panics, Truth);

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn a_state_that_validates_is_finite_where_it_is_used(
        edits in prop::collection::vec(edit(), 0..24),
        robots in 0u32..8,
    ) {
        let mut m = apply::<State>(&edits);
        // Often keep the count small and valid so that the robot entries get checked.
        if robots > 0 {
            let off = std::mem::offset_of!(State, n_robots);
            m.bytes()[off..off + 4].copy_from_slice(&robots.to_le_bytes());
        }
        let s = m.get();
        if s.validate().is_ok() {
            prop_assert!(s.n_robots as usize <= mpl_schema::MAX_ROBOTS);
            for r in s.active() {
                for v in [r.pos, r.vel, r.meas_pos, r.meas_vel, r.shared_pos, r.shared_vel] {
                    prop_assert!(v.iter().all(|x| x.is_finite()), "{r:?}");
                }
            }
            prop_assert!(s.behaviour.iter().chain(&s.features).all(|x| x.is_finite()));
        }
    }
}
