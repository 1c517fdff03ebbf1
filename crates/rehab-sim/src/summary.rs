//! The end-of-session summary: common fields, then each kind's (filled in by its law).

use std::path::Path;

use serde::Serialize;

/// The end-of-session summary.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    /// Simulated time [s].
    pub simulated_s: f64,
    /// Wall time [s].
    pub wall_s: f64,
    /// Real-time factor.
    pub real_time_factor: f64,
    /// Circle: the path score of Blokkum §2.6 (0–100); None for other kinds.
    pub score: Option<f64>,
    /// Circle: turns around the circle; None for other kinds.
    pub turns: Option<f64>,
    /// Force error mean [N]: the circle's F_ref − total while triggered after the first
    /// 2 s (None when no such sample: a session of 2 s or less, or a patient who never
    /// triggers), or teaching-in's sensed force error over its steady phase (None when a
    /// stop cut it); None for other kinds.
    pub force_error_mean_n: Option<f64>,
    /// Force error RMS [N], as the mean.
    pub force_error_rms_n: Option<f64>,
    /// Force error peak [N], as the mean (teaching-in: over the whole run).
    pub force_error_peak_n: Option<f64>,
    /// Circle: variance of the total force along the path [N²] while triggered after 2 s.
    pub total_force_variance_n2: Option<f64>,
    /// Circle: mean total force along the path [N] while triggered after 2 s.
    pub total_force_mean_n: Option<f64>,
    /// Circle: mean robot force along the path [N].
    pub control_force_mean_n: Option<f64>,
    /// Circle: share of the positive work done by the robot.
    pub assistance_ratio: Option<f64>,
    /// Circle: radial error RMS [m].
    pub radial_error_rms_m: Option<f64>,
    /// Peak tracking error [m]: the circle's radial error, the replay's or the singularity
    /// pass's distance to the commanded point; None for other kinds.
    pub radial_error_peak_m: Option<f64>,
    /// Moughamir flexion: the mean α index; None for kinds without Moughamir's weighting.
    pub alpha_index: Option<f64>,
    /// Circle: fraction of controller samples with the trigger on.
    pub triggered_fraction: Option<f64>,
    /// Safety events.
    pub safety_events: usize,
    /// Final supervisor state.
    pub safety_state: String,
    /// Messages written per topic.
    pub messages: std::collections::BTreeMap<String, u64>,
    /// Log file, if any.
    pub log: Option<String>,
    /// The session stopped early on Ctrl-C.
    pub interrupted: bool,
    /// Teaching-in: the steady force-error ratio |ΔF/F0| measured (Kovács & Stépán eq. 7).
    pub force_error_ratio: Option<f64>,
    /// Teaching-in: the frequency of the sensed force's vibration [Hz], reported only when
    /// the oscillation grows (a self-excited vibration, Kovács & Stépán §4); a decaying
    /// oscillation is no vibration (None).
    pub vibration_hz: Option<f64>,
    /// Teaching-in: the measured growth of the sensed force's oscillation per controller
    /// sample, from its envelope before any stop (None: too few half cycles to measure).
    pub growth_per_sample: Option<f64>,
    /// Teaching-in: the spectral radius ρ the analysis gives for the same m2, s2, s1, τ and kp
    /// (Kovács & Stépán eq. (17)); None where the analysis does not describe the session
    /// (d ≠ 1, a damped relaxer, the guard scheduling kp, or an arm in the cuff).
    pub spectral_radius: Option<f64>,
    /// Moughamir flexion: mean distance of the flange to the desired point [m].
    pub mean_position_error_m: Option<f64>,
    /// Moughamir flexion: time to reach the last point [s] (None: not reached).
    pub completed_s: Option<f64>,
    /// Peak joint speed [rad/s] over the session (every kind; the UR5's limit is π).
    pub peak_joint_speed_rad_per_s: Option<f64>,
    /// Peak TCP (orthosis frame) speed [m/s] over the session.
    pub peak_tcp_speed_m_per_s: f64,
    /// The session kind (`controller.kind`).
    pub kind: String,
    /// When the supervisor first stopped the arm [s] (None: it never did).
    pub stopped_at_s: Option<f64>,
    /// From that stop until every joint stayed below 0.02 rad/s [s] (None: no stop, or the
    /// session ended before the arm came to rest).
    pub rest_after_stop_s: Option<f64>,
    /// Singularity-robust region switches (singularity pass).
    pub region_switches: Option<u32>,
    /// Teaching-in with the stability guard on: what it estimated and scheduled.
    pub guard: Option<GuardSummary>,
    /// With the articulated arm: the largest stretch-reflex torque [N·m] (either joint).
    pub reflex_peak_nm: Option<f64>,
}

/// The stability guard's record over a session (`rehab_core::control::guard`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GuardSummary {
    /// Its stiffness estimate ŝ at the end [N/m].
    pub stiffness_n_per_m: f64,
    /// kp_crit at that estimate, Kovács & Stépán eq. (39) [s/kg].
    pub kp_crit_s_per_kg: f64,
    /// The gain it scheduled at the end [s/kg].
    pub kp_s_per_kg: f64,
    /// The gain asked for, `controller.kp_s_per_kg` [s/kg].
    pub kp_nominal_s_per_kg: f64,
    /// The smallest margin 1 − kp/kp_crit over the second half of the session.
    pub margin_min: f64,
}

impl Summary {
    /// A summary with the clock filled in and every kind's measure absent (each kind's law
    /// fills in its own).
    #[must_use]
    pub fn timed(simulated_s: f64, wall_s: f64, out: Option<&Path>, interrupted: bool) -> Self {
        Self {
            simulated_s,
            wall_s,
            real_time_factor: if wall_s > 0.0 {
                simulated_s / wall_s
            } else {
                0.0
            },
            score: None,
            turns: None,
            force_error_mean_n: None,
            force_error_rms_n: None,
            force_error_peak_n: None,
            total_force_variance_n2: None,
            total_force_mean_n: None,
            control_force_mean_n: None,
            assistance_ratio: None,
            radial_error_rms_m: None,
            radial_error_peak_m: None,
            alpha_index: None,
            triggered_fraction: None,
            safety_events: 0,
            safety_state: "normal".to_string(),
            messages: std::collections::BTreeMap::new(),
            log: out.map(|p| p.display().to_string()),
            interrupted,
            force_error_ratio: None,
            vibration_hz: None,
            growth_per_sample: None,
            spectral_radius: None,
            mean_position_error_m: None,
            completed_s: None,
            peak_joint_speed_rad_per_s: None,
            peak_tcp_speed_m_per_s: 0.0,
            kind: String::new(),
            stopped_at_s: None,
            rest_after_stop_s: None,
            region_switches: None,
            guard: None,
            reflex_peak_nm: None,
        }
    }
}
