//! `rehab-sim certify`: the robust certificate of the teaching-in loop from the command line
//! ([`rehab_core::analysis::robust`]): one quadratic Lyapunov function common to the exact
//! maps (Kovács & Stépán eq. (17), any delay) over intervals of the relaxer stiffness s2, the
//! sampling time τ and the delay d, at a gain kp; and the largest gain so certified.

use rehab_core::analysis::robust::{certify_teaching_in, max_certified_gain, Uncertainty};
use rehab_core::analysis::TeachingIn;
use serde::Serialize;

use crate::error::SimError;

/// What a certificate proves and what it does not (the module docs of
/// [`rehab_core::analysis::robust`]), written into every report.
pub const PROOF_LIMITS: &str = "With V(z) = z'Pz, V(M_i z) <= rho^2 V(z) for every sampled \
    map M_i: the force-error dynamics decay at least as rho^k (times sqrt(cond P)) under \
    arbitrary switching among the sampled (s2, tau, d) at every sample. Not proven: stability \
    between the grid points (only the sampled maps are certified; a dense grid makes a gap \
    unlikely, and worst_frozen_radius checks each sampled map alone), and anything about \
    nonlinear effects (saturation, friction) or dynamics the linear model leaves out. The \
    free translation mode (multiplier 1) is removed exactly before the search.";

/// A certification request (defaults: Kovács & Stépán's case-study device).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Request {
    /// Handle mass m2 [kg] (case study 3).
    pub m2_kg: f64,
    /// F/T-sensor stiffness s1 [N/m] (`None`: rigid sensor, eq. (17)).
    pub s1_n_per_m: Option<f64>,
    /// The stiffness interval [N/m].
    pub s2_n_per_m: (f64, f64),
    /// The sampling-time interval [s] (equal ends: fixed).
    pub tau_s: (f64, f64),
    /// The delays [samples].
    pub delays: Vec<usize>,
    /// Grid points per interval.
    pub points: usize,
    /// The gain to certify [s/kg].
    pub kp_s_per_kg: f64,
    /// Also search the largest certifiable gain (a bisection of SDPs).
    pub max_gain: bool,
}

impl Default for Request {
    fn default() -> Self {
        Self {
            m2_kg: 3.0,
            s1_n_per_m: None,
            s2_n_per_m: (800.0, 1600.0),
            tau_s: (0.03, 0.03),
            delays: vec![1],
            points: 12,
            kp_s_per_kg: 0.015,
            max_gain: true,
        }
    }
}

/// The certificate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// What was asked.
    pub request: Request,
    /// A common Lyapunov function with ρ < 1 was found and verified for `kp_s_per_kg`.
    pub certified: bool,
    /// Its verified decay rate ρ per sample (`None`: not certified).
    pub decay_rate: Option<f64>,
    /// Largest spectral radius of the sampled frozen maps (a lower bound for any ρ).
    pub worst_frozen_radius: f64,
    /// Number of maps certified together.
    pub maps: usize,
    /// The largest certified gain [s/kg] (bisection to 0.1 %; `None`: not asked, or no
    /// positive gain certifies).
    pub max_certified_gain_s_per_kg: Option<f64>,
    /// The frozen critical gain at the stiffest, slowest corner (eq. (39) for d = 1) [s/kg],
    /// the search's upper bound.
    pub frozen_limit_s_per_kg: Option<f64>,
    /// What the certificate proves and what it does not.
    pub limits: &'static str,
}

/// Largest number of maps a request may ask for (each is an LMI block of the SDP).
pub const MAX_MAPS: usize = 4096;

/// Certify.
///
/// # Errors
/// [`SimError::Rehab`] naming the field for a bad device, interval, delay or grid;
/// [`SimError::Certify`] for a grid of more than [`MAX_MAPS`] maps.
pub fn certify(req: &Request) -> Result<Report, SimError> {
    let grid = req
        .points
        .saturating_mul(req.points)
        .saturating_mul(req.delays.len());
    if grid > MAX_MAPS {
        return Err(SimError::Certify(format!(
            "--points {} with {} delays gives {grid} maps; at most {MAX_MAPS}",
            req.points,
            req.delays.len()
        )));
    }
    if let Some(d) = req.delays.iter().find(|&&d| d == 0 || d > 8) {
        return Err(SimError::Certify(format!(
            "--delay {d}: delays are 1..=8 samples"
        )));
    }
    let base = TeachingIn::new(req.m2_kg, req.s2_n_per_m.0, req.tau_s.0, req.s1_n_per_m)?;
    let unc = Uncertainty {
        s2_n_per_m: req.s2_n_per_m,
        tau_s: req.tau_s,
        delays: req.delays.clone(),
        points: req.points,
    };
    let rep = certify_teaching_in(&base, req.kp_s_per_kg, &unc, 1e-3)?;
    let corner = TeachingIn::new(req.m2_kg, req.s2_n_per_m.1, req.tau_s.1, req.s1_n_per_m)?;
    let max = if req.max_gain {
        match max_certified_gain(&base, &unc, 1e-3) {
            Ok((kp, _)) => Some(kp),
            Err(rehab_core::RehabError::Numerical { .. }) => None,
            Err(e) => return Err(e.into()),
        }
    } else {
        None
    };
    Ok(Report {
        request: req.clone(),
        certified: rep.certified,
        decay_rate: rep.decay_rate,
        worst_frozen_radius: rep.worst_frozen_radius,
        maps: rep.maps,
        max_certified_gain_s_per_kg: max,
        frozen_limit_s_per_kg: corner.critical_gain(),
        limits: PROOF_LIMITS,
    })
}

/// An interval `a:b` or a single value `a` (both ends a) of finite numbers, `name` in
/// errors.
///
/// # Errors
/// [`SimError::Certify`] naming `name`.
pub fn parse_interval(text: &str, name: &str) -> Result<(f64, f64), SimError> {
    let num = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                SimError::Certify(format!(
                    "{name} `{text}`: expected a finite number or an interval MIN:MAX"
                ))
            })
    };
    let (a, b) = match text.split_once(':') {
        Some((a, b)) => (num(a)?, num(b)?),
        None => {
            let v = num(text)?;
            (v, v)
        }
    };
    if a > b {
        return Err(SimError::Certify(format!(
            "{name} `{text}`: MIN must not exceed MAX"
        )));
    }
    Ok((a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_parse_or_name_the_flag() {
        assert_eq!(parse_interval("800:1600", "--s2").unwrap(), (800.0, 1600.0));
        assert_eq!(parse_interval("0.03", "--tau").unwrap(), (0.03, 0.03));
        for bad in ["1600:800", "a:1", "nan", ":", "1:inf"] {
            let e = parse_interval(bad, "--s2").unwrap_err().to_string();
            assert!(e.contains("--s2"), "{bad}: {e}");
        }
    }

    #[test]
    fn huge_grids_and_bad_delays_are_refused() {
        let e = certify(&Request {
            points: 1000,
            ..Request::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("at most 4096"), "{e}");
        let e = certify(&Request {
            delays: vec![0],
            ..Request::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("--delay 0"), "{e}");
    }
}
