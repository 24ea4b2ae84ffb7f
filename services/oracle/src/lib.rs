//! The oracle library: simulated supervisors (user profiles, true preference h*, the
//! instruction model of paper eq. 3, interventions).
//!
//! Not implemented yet: this crate reserves its place in the workspace; the user model lands
//! with the oracle issue (#6). `mpl launch` refuses a launch file that starts an oracle.
