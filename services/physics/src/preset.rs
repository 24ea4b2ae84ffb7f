//! The two flaw presets of spec/flocking.md section 4 ("paper-like" and "AirSim-like").

use serde::{Deserialize, Serialize};

/// Named presets selectable in launch.toml (`[physics] preset = "airsim" | "paper"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PresetName {
    /// Project default: 0.1 s delay, τ = 0.3 s, OU GPS error (σ_p 0.1 m).
    #[default]
    Airsim,
    /// [RS] defaults: 1 s delay, τ = 1 s, 0.2 s control refresh.
    Paper,
}

/// Every parameter of the agent model's flaws.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlawPreset {
    /// Integration step dt, s.
    pub dt: f64,
    /// Control / GPS refresh t_upd, s (the control tick).
    pub t_upd: f64,
    /// Communication delay t_del, s.
    pub t_del: f64,
    /// Horizontal velocity tracking time constant τ, s.
    pub tau: f64,
    /// Vertical velocity tracking time constant τ_z, s.
    pub tau_z: f64,
    /// Acceleration limit a_max, m/s².
    pub a_max: f64,
    /// Communication range r_c, m.
    pub r_c: f64,
    /// Stationary standard deviation σ_p of the GPS position error, m (xy).
    pub gps_sigma: f64,
    /// Correlation time T_gps of the GPS error, s.
    pub gps_tau: f64,
    /// Outer noise σ_out, m²/s³ (xy).
    pub sigma_out: f64,
    /// Packet-loss probability scale P_loss.
    pub p_loss: f64,
    /// Packet-loss distance scale r_loss, m.
    pub r_loss: f64,
    /// Collision distance r_coll between robot centres, m.
    pub r_coll: f64,
}

impl FlawPreset {
    /// The preset with this name.
    pub fn named(name: PresetName) -> Self {
        match name {
            PresetName::Airsim => Self::airsim(),
            PresetName::Paper => Self::paper(),
        }
    }

    /// Project default (AirSim-like flaws).
    pub fn airsim() -> Self {
        Self {
            dt: 0.01,
            t_upd: 0.05,
            t_del: 0.1,
            tau: 0.3,
            tau_z: 0.3,
            a_max: 6.0,
            r_c: 100.0,
            gps_sigma: 0.1,
            gps_tau: 10.0,
            sigma_out: 0.05,
            p_loss: 0.0,
            r_loss: 80.0,
            r_coll: 1.0,
        }
    }

    /// Paper-like flaws ([RS] defaults). The GPS error uses the OU substitute the spec allows,
    /// with the 0.5 m position noise quoted for this preset.
    pub fn paper() -> Self {
        Self {
            dt: 0.01,
            t_upd: 0.2,
            t_del: 1.0,
            tau: 1.0,
            tau_z: 1.0,
            a_max: 6.0,
            r_c: 100.0,
            gps_sigma: 0.5,
            gps_tau: 10.0,
            sigma_out: 0.2,
            p_loss: 0.0,
            r_loss: 80.0,
            r_coll: 3.0,
        }
    }

    /// Integration sub-steps per control tick of length `tick_s`.
    pub fn substeps(&self, tick_s: f64) -> usize {
        ((tick_s / self.dt).round() as usize).max(1)
    }
}
