//! The planner library: A* waypoints over the site, IRIS convex free regions around the team
//! (clarabel) and feasibility bounds for the preferences.
//!
//! Not implemented yet: this crate reserves its place in the workspace; the algorithms land
//! with the planner issue (#5). `mpl launch` refuses a launch file that starts a planner.
