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

/// The scenario table of docs/sessions.md (`rehab-sim report scenarios`): every shipped
/// scenario of `dir` run as `rehab-sim run` runs it (its own duration, no log), one row each
/// with its first comment line and the figures of its kind, at the digits the page prints.
/// A scenario on a real robot (`session.plant = "ur"`) is listed, not run. Sessions run in
/// parallel; each is deterministic, so the table is too.
///
/// # Errors
/// A folder or file that cannot be read, a scenario refused, a session that fails.
pub fn scenarios_markdown(dir: &std::path::Path) -> Result<String, crate::error::SimError> {
    use rayon::prelude::*;
    let io = |p: &std::path::Path, e: std::io::Error| crate::error::SimError::Io {
        path: p.display().to_string(),
        err: e,
    };
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| io(dir, e))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    let rows = files
        .par_iter()
        .map(|p| {
            let text = std::fs::read_to_string(p).map_err(|e| io(p, e))?;
            let name = p.file_stem().map_or(String::new(), |s| s.to_string_lossy().to_string());
            let what = first_sentence(&text);
            let sc = crate::scenario::Scenario::from_toml(&text, &p.display().to_string())?;
            if sc.session.plant == crate::plant::PlantKind::Ur {
                return Ok(format!(
                    "| `{name}` | {what} | a session on a UR: run against `serve-ur` or a robot (see On a real UR) |"
                ));
            }
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let s = crate::session::run(&sc, None, &stop, &mut |_| {})?;
            Ok(format!("| `{name}` | {what} | {} |", figures(&s)))
        })
        .collect::<Result<Vec<String>, crate::error::SimError>>()?;
    let mut out = String::from(
        "| scenario | what | measured on its plant (`rehab-sim report`) |\n|---|---|---|\n",
    );
    for r in rows {
        out.push_str(&r);
        out.push('\n');
    }
    Ok(out)
}

/// The first sentence of a scenario file's opening comment.
fn first_sentence(text: &str) -> String {
    let para: Vec<&str> = text
        .lines()
        .take_while(|l| l.starts_with('#'))
        .map(|l| l.trim_start_matches('#').trim())
        .collect();
    let joined = para.join(" ");
    // a sentence ends at ". " before a capital, not after an abbreviation
    let abbrev = ["al", "eq", "eqs", "Fig", "cf", "e.g", "i.e", "vs"];
    let end = joined
        .match_indices(". ")
        .find(|(i, _)| {
            let before = joined[..*i]
                .rsplit(|c: char| c.is_whitespace() || c == '(')
                .next();
            let after = joined[i + 2..].chars().next();
            !before.is_some_and(|w| abbrev.contains(&w)) && after.is_some_and(char::is_uppercase)
        })
        .map_or(joined.len(), |(i, _)| i + 1);
    let mut out = joined[..end].trim().replace('|', "/");
    if out.chars().count() > 160 {
        out = out.chars().take(159).collect::<String>();
        out = format!("{}…", out.rsplit_once(' ').map_or(out.as_str(), |(a, _)| a));
    }
    out
}

/// The figures of one session, by kind, then what every kind shares.
fn figures(s: &crate::summary::Summary) -> String {
    let mut parts: Vec<String> = Vec::new();
    parts.extend(s.section.brief());
    if let Some(r) = s.reflex_peak_nm {
        parts.push(format!("reflex ≤ {r:.2} N·m"));
    }
    parts.push(format!(
        "peak joint speed {}, {} event(s), {}{}",
        crate::kinds::fig_unit(s.peak_joint_speed_rad_per_s, 1.0, 2, "rad/s"),
        s.safety_events,
        s.safety_state,
        s.stopped_at_s
            .map_or_else(String::new, |t| format!(" (stop at {t:.3} s)"))
    ));
    parts.join("; ")
}

/// The case-study table of docs/sessions.md, Kovács & Stépán eqs. (37)–(41): the paper's
/// figures beside rehab's, computed here.
///
/// # Errors
/// The exact simulation or the analysis failing (never, for the case study).
pub fn case_study_markdown() -> Result<String, crate::error::SimError> {
    use rehab_core::analysis::sim::{
        measure_period, simulate_teaching_in, steady_force_error_ratio_exact,
    };
    use rehab_core::analysis::teaching_in::{deadbeat_point, spectral_radius_23};
    let ti = TeachingIn::case_study(false);
    let kc = ti.critical_gain().unwrap_or(f64::NAN);
    let w = ti.ns_omega().unwrap_or(f64::NAN);
    let fz = ti.ns_frequency_hz().unwrap_or(f64::NAN);
    let exact = -steady_force_error_ratio_exact(&ti, 0.01)?;
    let (t, fe) = simulate_teaching_in(&ti, 1.01 * kc, &|_| 5.0, 20.0, 20)?;
    let period = measure_period(&t, &fe, 5.0).unwrap_or(f64::NAN);
    let (g, p) = deadbeat_point();
    let rows = [
        ("γ = ωn τ", "0.6".to_string(), format!("{:.6}", ti.gamma())),
        (
            "stiffness limit (38)",
            "8200 N/m".into(),
            format!("{:.1} N/m", ti.stiffness_limit_n_per_m()),
        ),
        (
            "critical gain (39)",
            "0.024 s/kg".into(),
            format!("{kc:.6} s/kg"),
        ),
        (
            "force-error ratio at kp_crit (40)",
            "> 0.4".into(),
            format!("{:.3}", ti.force_error_ratio(kc)),
        ),
        (
            "force-error ratio at kp = 0.01 (7)",
            "0.6".into(),
            format!(
                "{:.4} (eq. 7); exact sampled steady state {exact:.4}",
                ti.force_error_ratio(0.01)
            ),
        ),
        (
            "NS frequency ω, f, T (41)",
            "1.239, 6.575 Hz, 0.152 s".into(),
            format!("{w:.5}, {fz:.4} Hz, {:.5} s", 1.0 / fz),
        ),
        (
            "period of the exact simulation at 1.01 kp_crit",
            "0.152 s".into(),
            format!(
                "{period:.5} s ({:+.2} % from 1/f)",
                (period * fz - 1.0) * 100.0
            ),
        ),
        (
            "deadbeat point (36)",
            "γ = π/3, p = −1/√3".into(),
            format!(
                "γ = {g:.6}, p = {p:.6}, ρ = {:.1e}",
                spectral_radius_23(g, p)
            ),
        ),
    ];
    let mut out =
        String::from("| quantity | paper | rehab (`rehab-sim report`) |\n|---|---|---|\n");
    for (q, paper, ours) in rows {
        out.push_str(&format!("| {q} | {paper} | {ours} |\n"));
    }
    Ok(out)
}
