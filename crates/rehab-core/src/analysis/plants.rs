//! Ready-made continuous plants for [`SampledLoop`](super::sampled::SampledLoop).
//!
//! Every plant names its states, inputs and outputs with units. Velocity-commanded devices
//! (the teaching-in device and the human–machine chain) have one free translation mode,
//! multiplier +1, as in Kovács & Stépán eq. (23).

use nalgebra::DMatrix;

use crate::error::{non_negative, positive, RehabError};

use super::sampled::ContinuousPlant;

fn named(mut p: ContinuousPlant, names: &[&str], free_modes: usize) -> ContinuousPlant {
    p.state_names = names.iter().map(|s| (*s).to_string()).collect();
    p.free_modes = free_modes;
    p
}

/// The teaching-in device of Kovács & Stépán eqs. (3)–(5), rigid sensor (s = s2) or the
/// series stiffness s = s1·s2/(s1 + s2).
///
/// - states: (x1 − x2 [m], ẋ2 [m/s]), the paper's y (eq. (5));
/// - input: commanded TCP velocity ẋ1 [m/s];
/// - outputs: sensed force s·(x1 − x2) [N], handle velocity ẋ2 [m/s];
/// - disturbance: the therapist's force F [N] on m2.
///
/// # Errors
/// [`RehabError::OutOfRange`] naming `m2_kg` or `stiffness_n_per_m`.
pub fn teaching_in(m2_kg: f64, stiffness_n_per_m: f64) -> Result<ContinuousPlant, RehabError> {
    positive("m2_kg", m2_kg)?;
    positive("stiffness_n_per_m", stiffness_n_per_m)?;
    let s = stiffness_n_per_m;
    let a = DMatrix::from_row_slice(2, 2, &[0.0, -1.0, s / m2_kg, 0.0]);
    let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
    let c = DMatrix::from_row_slice(2, 2, &[s, 0.0, 0.0, 1.0]);
    let e = DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / m2_kg]);
    Ok(named(
        ContinuousPlant::new(a, b, c, e)?,
        &["x1-x2 [m]", "v2 [m/s]"],
        1,
    ))
}

/// The teaching-in device with a finite F/T-sensor stiffness s1 and the mass m_s of the parts
/// between sensor and relaxer (quick changer, part of the relaxer; Kovács & Stépán Fig. 1 and
/// §2.1). The TCP x1 pulls the node x_s through s1; the node pulls the handle x2 through s2.
///
/// - states: (x1 − x_s [m], x_s − x2 [m], ẋ_s [m/s], ẋ2 [m/s]);
/// - input: commanded TCP velocity ẋ1 [m/s];
/// - outputs: sensed force s1·(x1 − x_s) [N], handle velocity ẋ2 [m/s];
/// - disturbance: the therapist's force F [N] on m2.
///
/// With `ms_kg = 0` the node is massless and the plant reduces to [`teaching_in`] with the
/// series stiffness.
///
/// # Errors
/// [`RehabError::OutOfRange`] naming `m2_kg`, `s1_n_per_m`, `s2_n_per_m` or `ms_kg`.
pub fn teaching_in_with_sensor(
    m2_kg: f64,
    s1_n_per_m: f64,
    s2_n_per_m: f64,
    ms_kg: f64,
) -> Result<ContinuousPlant, RehabError> {
    positive("m2_kg", m2_kg)?;
    positive("s1_n_per_m", s1_n_per_m)?;
    positive("s2_n_per_m", s2_n_per_m)?;
    non_negative("ms_kg", ms_kg)?;
    if ms_kg == 0.0 {
        return teaching_in(m2_kg, s1_n_per_m * s2_n_per_m / (s1_n_per_m + s2_n_per_m));
    }
    let (s1, s2, ms, m2) = (s1_n_per_m, s2_n_per_m, ms_kg, m2_kg);
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(4, 4, &[
        0.0, 0.0, -1.0, 0.0,
        0.0, 0.0, 1.0, -1.0,
        s1 / ms, -s2 / ms, 0.0, 0.0,
        0.0, s2 / m2, 0.0, 0.0,
    ]);
    let b = DMatrix::from_row_slice(4, 1, &[1.0, 0.0, 0.0, 0.0]);
    let c = DMatrix::from_row_slice(2, 4, &[s1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    let e = DMatrix::from_row_slice(4, 1, &[0.0, 0.0, 0.0, 1.0 / m2]);
    Ok(named(
        ContinuousPlant::new(a, b, c, e)?,
        &["x1-xs [m]", "xs-x2 [m]", "vs [m/s]", "v2 [m/s]"],
        1,
    ))
}

/// Parameters of the 3-DOF human–machine chain of Kovács & Stépán Fig. 2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainParams {
    /// Robot arm mass m1 [kg] (reflected at the TCP along the force axis).
    pub m1_kg: f64,
    /// Gain of the robot's inner velocity servo k_v [N·s/m]: m1·ẍ1 = k_v·(u − ẋ1) − …
    pub kv_n_s_per_m: f64,
    /// Orthosis (outer shell) mass m2 [kg].
    pub m2_kg: f64,
    /// Sensor + relaxer stiffness between robot and orthosis s2 [N/m].
    pub s2_n_per_m: f64,
    /// Upper-arm mass m3 [kg].
    pub m3_kg: f64,
    /// Upper-arm stiffness s3 [N/m] between orthosis and arm.
    pub s3_n_per_m: f64,
    /// Upper-arm damping d3 [N·s/m] between orthosis and arm.
    pub d3_n_s_per_m: f64,
}

impl Default for ChainParams {
    /// The case-study device (m2 = 3 kg, s2 = 1200 N/m) on a UR5-sized robot with a stiff
    /// velocity servo (m1 = 15 kg, k_v = 15·2π·20 N·s/m, i.e. a 20 Hz servo bandwidth) and an
    /// upper arm of 2 kg, 500 N/m, 20 N·s/m.
    fn default() -> Self {
        Self {
            m1_kg: 15.0,
            kv_n_s_per_m: 15.0 * 2.0 * core::f64::consts::PI * 20.0,
            m2_kg: 3.0,
            s2_n_per_m: 1200.0,
            m3_kg: 2.0,
            s3_n_per_m: 500.0,
            d3_n_s_per_m: 20.0,
        }
    }
}

/// The 3-DOF human–machine chain of Kovács & Stépán Fig. 2: robot m1 with an inner velocity
/// loop, orthosis m2 behind the sensor/relaxer spring s2, and the patient's upper arm m3
/// coupled to the orthosis through s3, d3.
///
/// - states: (x1 − x2 [m], x2 − x3 [m], ẋ1, ẋ2, ẋ3 [m/s]);
/// - input: commanded TCP velocity u [m/s], tracked by the servo;
/// - outputs: sensed force s2·(x1 − x2) [N], orthosis velocity ẋ2 [m/s];
/// - disturbance: the therapist's force F [N] on m2.
///
/// # Errors
/// [`RehabError::OutOfRange`] naming the first invalid field of [`ChainParams`].
pub fn human_machine_chain(p: &ChainParams) -> Result<ContinuousPlant, RehabError> {
    positive("m1_kg", p.m1_kg)?;
    positive("kv_n_s_per_m", p.kv_n_s_per_m)?;
    positive("m2_kg", p.m2_kg)?;
    positive("s2_n_per_m", p.s2_n_per_m)?;
    positive("m3_kg", p.m3_kg)?;
    non_negative("s3_n_per_m", p.s3_n_per_m)?;
    non_negative("d3_n_s_per_m", p.d3_n_s_per_m)?;
    let (m1, kv, m2, s2, m3, s3, d3) = (
        p.m1_kg,
        p.kv_n_s_per_m,
        p.m2_kg,
        p.s2_n_per_m,
        p.m3_kg,
        p.s3_n_per_m,
        p.d3_n_s_per_m,
    );
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(5, 5, &[
        0.0, 0.0, 1.0, -1.0, 0.0,
        0.0, 0.0, 0.0, 1.0, -1.0,
        -s2 / m1, 0.0, -kv / m1, 0.0, 0.0,
        s2 / m2, -s3 / m2, 0.0, -d3 / m2, d3 / m2,
        0.0, s3 / m3, 0.0, d3 / m3, -d3 / m3,
    ]);
    let b = DMatrix::from_row_slice(5, 1, &[0.0, 0.0, kv / m1, 0.0, 0.0]);
    #[rustfmt::skip]
    let c = DMatrix::from_row_slice(2, 5, &[
        s2, 0.0, 0.0, 0.0, 0.0,
        0.0, 0.0, 0.0, 1.0, 0.0,
    ]);
    let e = DMatrix::from_row_slice(5, 1, &[0.0, 0.0, 0.0, 1.0 / m2, 0.0]);
    Ok(named(
        ContinuousPlant::new(a, b, c, e)?,
        &["x1-x2 [m]", "x2-x3 [m]", "v1 [m/s]", "v2 [m/s]", "v3 [m/s]"],
        1,
    ))
}

/// A mass–spring–damper m·ẍ + b·ẋ + k·x = u + w for impedance and admittance loops
/// (Blokkum §3.1, eq. (3.1)).
///
/// - states: (x [m], ẋ [m/s]); input: actuator force u [N]; outputs: x [m], ẋ [m/s];
/// - disturbance: external force w [N].
///
/// # Errors
/// [`RehabError::OutOfRange`] naming `mass_kg`, `damping_n_s_per_m` or `stiffness_n_per_m`.
pub fn mass_spring_damper(
    mass_kg: f64,
    damping_n_s_per_m: f64,
    stiffness_n_per_m: f64,
) -> Result<ContinuousPlant, RehabError> {
    positive("mass_kg", mass_kg)?;
    non_negative("damping_n_s_per_m", damping_n_s_per_m)?;
    non_negative("stiffness_n_per_m", stiffness_n_per_m)?;
    let (m, b, k) = (mass_kg, damping_n_s_per_m, stiffness_n_per_m);
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / m, -b / m]);
    let bm = DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / m]);
    let c = DMatrix::identity(2, 2);
    let e = bm.clone();
    Ok(named(
        ContinuousPlant::new(a, bm, c, e)?,
        &["x [m]", "v [m/s]"],
        0,
    ))
}
