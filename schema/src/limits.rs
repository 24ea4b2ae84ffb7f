//! Compile-time bounds of every array in the schema.

/// Largest team a message can carry (robots per `state` / `command`).
pub const MAX_ROBOTS: usize = 1024;
/// Largest number of convex obstacle pieces in a `scene`.
pub const MAX_OBSTACLES: usize = 1024;
/// Largest number of search targets (victims, fire spots) in a `scene`.
pub const MAX_TARGETS: usize = 64;
/// Largest number of waypoints in a `plan`.
pub const MAX_WAYPOINTS: usize = 64;
/// Largest number of half-space faces of an IRIS region in a `plan`.
pub const MAX_FACES: usize = 128;
/// Length of the feature vector I (spec/mpl.md section 2).
pub const N_FEATURES: usize = 20;
/// Number of behaviours in a preference H (inner distance, height, speed, safety distance).
pub const N_BEHAVIOURS: usize = 4;
/// Bytes of a fixed-size, NUL-padded identifier (user id, service name).
pub const ID_LEN: usize = 32;
