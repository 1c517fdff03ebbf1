//! JSON reports of the teaching-in analysis (the `rehab-sim analyze teaching-in --json` output).

use rehab_core::analysis::TeachingIn;
use serde_json::{json, Map, Value};

/// The analysis of one teaching-in device, and of one gain when `kp` is given.
///
/// Keys (Kovács & Stépán): `omega_n` [rad/s], `gamma` [1], `stiffness_limit` [N/m] (eq. (38)),
/// `critical_gain` [s/kg] (eq. (39), null when none), `ns_omega` [1] and `ns_frequency_hz`
/// [Hz] (eqs. (32)–(33), (41)); with `kp`: `p` [1], `force_error_ratio` [1] (eq. (7)),
/// `multipliers` (all three, [re, im]), `spectral_radius` (max |μ2,3|), `stable` and
/// `bifurcation` (the nearest boundary along p with its type, §5.1).
#[must_use]
pub fn teaching_in_json(ti: &TeachingIn, kp: Option<f64>) -> Value {
    let mut m = Map::new();
    m.insert("m2_kg".into(), json!(ti.m2_kg));
    m.insert("s2_n_per_m".into(), json!(ti.s2_n_per_m));
    m.insert("s1_n_per_m".into(), json!(ti.s1_n_per_m));
    m.insert("tau_s".into(), json!(ti.tau_s));
    m.insert("omega_n".into(), json!(ti.omega_n()));
    m.insert("gamma".into(), json!(ti.gamma()));
    m.insert(
        "stiffness_limit".into(),
        json!(ti.stiffness_limit_n_per_m()),
    );
    m.insert("critical_gain".into(), json!(ti.critical_gain()));
    m.insert("ns_omega".into(), json!(ti.ns_omega()));
    m.insert("ns_frequency_hz".into(), json!(ti.ns_frequency_hz()));
    if let Some(kp) = kp {
        m.insert("kp".into(), json!(kp));
        m.insert("p".into(), json!(ti.p(kp)));
        m.insert("force_error_ratio".into(), json!(ti.force_error_ratio(kp)));
        let mu: Vec<[f64; 2]> = ti.multipliers(kp).iter().map(|z| [z.re, z.im]).collect();
        m.insert("multipliers".into(), json!(mu));
        m.insert("spectral_radius".into(), json!(ti.spectral_radius(kp)));
        m.insert("stable".into(), json!(ti.is_stable(kp)));
        let b = ti.bifurcation(kp).map(|b| {
            json!({
                "type": b.kind.name(),
                "coefficient": format!("a{}", b.coefficient),
                "p_boundary": b.p_boundary,
                "distance_p": b.distance,
                "kp_boundary": ti.kp_from_p(b.p_boundary),
            })
        });
        m.insert("bifurcation".into(), json!(b));
    }
    Value::Object(m)
}

/// The same analysis as readable text.
#[must_use]
pub fn teaching_in_text(ti: &TeachingIn, kp: Option<f64>) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "teaching-in device (Kovács & Stépán 2002)");
    let _ = writeln!(
        s,
        "  m2 = {} kg, s2 = {} N/m, tau = {} s, s1 = {}",
        ti.m2_kg,
        ti.s2_n_per_m,
        ti.tau_s,
        ti.s1_n_per_m
            .map_or_else(|| "rigid".to_string(), |v| format!("{v} N/m"))
    );
    let _ = writeln!(
        s,
        "  omega_n          = {:.6} rad/s   (eq. 5)",
        ti.omega_n()
    );
    let _ = writeln!(s, "  gamma            = {:.6}         (eq. 22)", ti.gamma());
    let _ = writeln!(
        s,
        "  stiffness limit  = {:.1} N/m      (eq. 38)",
        ti.stiffness_limit_n_per_m()
    );
    match ti.critical_gain() {
        Some(k) => {
            let _ = writeln!(s, "  critical gain    = {k:.6} s/kg   (eq. 39)");
        }
        None => {
            let _ = writeln!(s, "  critical gain    = none: no positive gain is stable");
        }
    }
    if let (Some(w), Some(f)) = (ti.ns_omega(), ti.ns_frequency_hz()) {
        let _ = writeln!(
            s,
            "  NS vibration     = omega {w:.4}, f = {f:.4} Hz, T = {:.4} s (eqs. 32-33)",
            1.0 / f
        );
    }
    if let Some(kp) = kp {
        let _ = writeln!(s, "  at kp = {kp} s/kg: p = {:.6}", ti.p(kp));
        let _ = writeln!(
            s,
            "    force error ratio = {:.6} (eq. 7)",
            ti.force_error_ratio(kp)
        );
        for (i, z) in ti.multipliers(kp).iter().enumerate() {
            let _ = writeln!(
                s,
                "    mu{} = {:+.6} {:+.6}i  |mu| = {:.6}",
                i + 1,
                z.re,
                z.im,
                z.norm()
            );
        }
        let _ = writeln!(
            s,
            "    spectral radius = {:.6}  -> {}",
            ti.spectral_radius(kp),
            if ti.is_stable(kp) {
                "stable"
            } else {
                "UNSTABLE"
            }
        );
        if let Some(b) = ti.bifurcation(kp) {
            let _ = writeln!(
                s,
                "    nearest boundary: a{} = 0 ({}), at kp = {:.6} s/kg",
                b.coefficient,
                b.kind.name(),
                ti.kp_from_p(b.p_boundary)
            );
        }
    }
    s
}
