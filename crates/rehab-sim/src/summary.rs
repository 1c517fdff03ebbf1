//! The end-of-session summary: the fields every session has, then one section per kind,
//! filled in by that kind's law. A section that does not apply is absent (and so are its
//! fields in the JSON, which stays flat: `summary["score"]` for a circle session); a figure
//! with nothing behind it is None, never a neutral 0.

use std::path::Path;

use serde::Serialize;
use serde_json::Value;

pub use crate::kinds::circle::CircleSummary;
pub use crate::kinds::flexion::FlexionSummary;
pub use crate::kinds::replay::{ReplaySummary, TrackingSummary};
pub use crate::kinds::singular_pass::PassSummary;
pub use crate::kinds::teaching::{GuardSummary, TeachingSummary};
pub use crate::kinds::Section;

/// The end-of-session summary.
#[derive(Debug, Clone, Serialize, PartialEq, schemars::JsonSchema)]
pub struct Summary {
    /// The session kind (`controller.kind`).
    pub kind: String,
    /// Simulated time [s].
    pub simulated_s: f64,
    /// Wall time [s].
    pub wall_s: f64,
    /// Real-time factor: simulated over wall time [1].
    pub real_time_factor: f64,
    /// Safety events [count] (each also on `/safety/events`).
    pub safety_events: usize,
    /// Final supervisor state.
    pub safety_state: String,
    /// When the supervisor first stopped the arm [s] (None: it never did).
    pub stopped_at_s: Option<f64>,
    /// From that stop until every joint stayed below 0.02 rad/s [s] (None: no stop, or the
    /// session ended before the arm came to rest).
    pub rest_after_stop_s: Option<f64>,
    /// Peak joint speed [rad/s] over the session (the UR5's limit is π; None only before a
    /// session has run).
    pub peak_joint_speed_rad_per_s: Option<f64>,
    /// Peak TCP (flange) speed [m/s] over the session.
    pub peak_tcp_speed_m_per_s: f64,
    /// Time the limiter scaled the law's command to keep the TCP and the joints under their
    /// speed limits, or to slow the TCP as the contact force rose [s] (hand guiding at
    /// reduced speed). The analysis in a kind's section describes the unlimited loop: while
    /// this grows, the session runs another, saturated loop.
    pub time_limited_s: f64,
    /// The longest stopping time of the stops that came to rest: from a stop's first event
    /// until every joint was below 0.02 rad/s [s] (None: no stop came to rest).
    pub worst_stopping_time_s: Option<f64>,
    /// The longest stopping distance of those stops: the TCP's travel along its path from
    /// the event to rest [m] (None: no stop came to rest).
    pub worst_stopping_distance_m: Option<f64>,
    /// The offset the F/T sensor's tare at the start took off every sample, sensor frame
    /// [N] (None: the ideal sensor, nothing to tare).
    pub sensor_tare_n: Option<[f64; 3]>,
    /// The largest disagreement between the F/T sensor's force and the force the joint
    /// torques imply, low-passed over 0.5 s [N] (the force-consistency check against
    /// `safety.max_sensor_drift_n`; None: not checked).
    pub peak_sensor_drift_n: Option<f64>,
    /// Every safety limit that differs from the patient default (`[safety]`), as
    /// `name = value (default d)`; empty when all are the default.
    pub limits_changed: Vec<String>,
    /// With the articulated arm: the largest stretch-reflex torque [N·m] (either joint; None:
    /// no articulated arm).
    pub reflex_peak_nm: Option<f64>,
    /// Messages written per topic.
    pub messages: std::collections::BTreeMap<String, u64>,
    /// The log file's path (None: no log, or the log on standard output).
    pub log: Option<String>,
    /// The figures the kind drew beside the log (PNG; none without a log file, or with the
    /// log on standard output).
    pub figures: Vec<String>,
    /// The session stopped early on Ctrl-C or SIGTERM.
    pub interrupted: bool,
    /// The kind's own section ([`crate::kinds::Kind::Section`]), flattened: its fields sit
    /// beside the common ones (`summary["score"]` for a circle session); absent before a
    /// session has run.
    #[serde(flatten)]
    #[schemars(skip)]
    pub section: Section,
    /// The robot and its link, on a UR over RTDE (None: a simulated plant, no robot).
    pub robot: Option<RobotSummary>,
}

/// A session on a UR over RTDE: the controller, the link as measured, and the loop's
/// stability at the delay measured.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct RobotSummary {
    /// URControl version, as the controller reports it (`v`).
    pub controller_version: String,
    /// The robot's serial number (None: RTDE does not carry it).
    pub serial_number: Option<String>,
    /// The command mode (`velocity`, `position`, `torque`).
    pub mode: String,
    /// The controller's period T [s].
    pub period_s: f64,
    /// Data packages received [count].
    pub packages: u64,
    /// Cycles [count] whose command came back late (round trip over one period) or whose package
    /// never came.
    pub missed_cycles: u64,
    /// Packages dropped behind a newer one in the socket [count].
    pub dropped_packages: u64,
    /// Round trips: `round_trip_periods[i]` cycles took i periods from the command to the
    /// program's echo (1: applied in time; the last bin is that many or more).
    pub round_trip_periods: Vec<u64>,
    /// The median round trip [periods] (None: no cycle).
    pub round_trip_p50_periods: Option<usize>,
    /// Its 99th percentile [periods].
    pub round_trip_p99_periods: Option<usize>,
    /// The PC's compute per cycle, package in to command out, median [s] (10 µs bins; None:
    /// no cycle).
    pub compute_p50_s: Option<f64>,
    /// Its 99th percentile [s].
    pub compute_p99_s: Option<f64>,
    /// The loop's delay as configured, d·τ [s] (the link's period inside it).
    pub delay_nominal_s: f64,
    /// The delay with the link's 99th-percentile round trip, d·τ + (p99 − 1)·T [s] (None: no
    /// cycle measured).
    pub delay_measured_s: Option<f64>,
    /// That delay in whole samples, rounded up (what the analysis below assumes) [samples]
    /// (None: no cycle measured).
    pub delay_bound_samples: Option<usize>,
    /// Teaching-in's gain in use [s/kg] (None: another kind).
    pub kp_s_per_kg: Option<f64>,
    /// kp_crit of the teaching-in loop at `delay_bound_samples` [s/kg] (Kovács & Stépán eq. (17)
    /// generalised to d samples; None: another kind, or no stable gain at that delay).
    pub kp_crit_at_measured_delay_s_per_kg: Option<f64>,
    /// The fault at the link or the robot that ended the session (None: it ended in order).
    pub fault: Option<String>,
}

/// One field of the summary, as [`fields`] lists it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FieldDoc {
    /// Its key in the summary's JSON; a nested one dotted (`robot.packages`, `guard.margin_min`).
    pub name: String,
    /// The kind whose section it belongs to (`controller.kind`); None: every session has it.
    pub kind: Option<&'static str>,
    /// Its JSON type (`number`, `integer`, `string`, `boolean`, `array`), `| null` when it
    /// can be null (None in Python).
    pub json_type: String,
    /// What it is, its unit in brackets and when it is None: the field's doc comment.
    pub description: String,
}

/// Every field of the summary, the common ones first, then each kind's section in the
/// [`crate::kinds::KINDS`] table's order; nested records (`robot`, a teaching-in's `guard`)
/// flattened to dotted names. Read from the structs' own doc comments (through their JSON
/// schema), so the docs, `rehab-sim fields` and Python's `rehab.sim.fields()` say the same.
#[must_use]
pub fn fields() -> Vec<FieldDoc> {
    let mut out = Vec::new();
    let common = schemars::schema_for!(Summary);
    walk(common.as_value(), common.as_value(), "", None, &mut out);
    for k in crate::kinds::KINDS {
        let s = (k.section_schema)();
        walk(s.as_value(), s.as_value(), "", Some(k.name), &mut out);
    }
    out
}

/// The definition a `$ref` names, or the schema itself.
fn resolve<'a>(root: &'a Value, s: &'a Value) -> &'a Value {
    s.get("$ref")
        .and_then(Value::as_str)
        .and_then(|r| r.strip_prefix("#/$defs/"))
        .and_then(|name| root.get("$defs").and_then(|d| d.get(name)))
        .unwrap_or(s)
}

/// A field's schema without its null: (the non-null schema, whether it may be null).
fn non_null<'a>(root: &'a Value, s: &'a Value) -> (&'a Value, bool) {
    if let Some(any) = s.get("anyOf").and_then(Value::as_array) {
        let null = any
            .iter()
            .any(|b| b.get("type") == Some(&Value::from("null")));
        if let Some(b) = any
            .iter()
            .find(|b| b.get("type") != Some(&Value::from("null")))
        {
            return (resolve(root, b), null);
        }
    }
    let s = resolve(root, s);
    match s.get("type") {
        Some(Value::Array(t)) => (s, t.iter().any(|x| x == "null")),
        _ => (s, false),
    }
}

fn json_type(s: &Value, nullable: bool) -> String {
    let t = match s.get("type") {
        Some(Value::String(t)) => t.clone(),
        Some(Value::Array(ts)) => ts
            .iter()
            .filter_map(Value::as_str)
            .filter(|t| *t != "null")
            .collect::<Vec<_>>()
            .join(" | "),
        _ => "object".to_string(),
    };
    if nullable {
        format!("{t} | null")
    } else {
        t
    }
}

fn walk(
    root: &Value,
    s: &Value,
    prefix: &str,
    kind: Option<&'static str>,
    out: &mut Vec<FieldDoc>,
) {
    let Some(props) = resolve(root, s)
        .get("properties")
        .and_then(Value::as_object)
    else {
        return;
    };
    for (name, p) in props {
        let (inner, nullable) = non_null(root, p);
        let dotted = format!("{prefix}{name}");
        let description = p
            .get("description")
            .or_else(|| inner.get("description"))
            .and_then(Value::as_str)
            .unwrap_or_default()
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        let nested = inner.get("properties").is_some();
        out.push(FieldDoc {
            name: dotted.clone(),
            kind,
            json_type: json_type(inner, nullable),
            description,
        });
        if nested {
            // a nested record: the record itself (whether it is there), then its fields, dotted
            walk(root, inner, &format!("{dotted}."), kind, out);
        }
    }
}

/// [`fields`] as a Markdown table per section (`rehab-sim fields --markdown`, the docs'
/// `docs/summary.md`).
#[must_use]
pub fn fields_markdown() -> String {
    let mut s = String::new();
    let mut section: Option<Option<&str>> = None;
    for f in fields() {
        if section != Some(f.kind) {
            section = Some(f.kind);
            let head = f.kind.map_or_else(
                || "### Every session".to_string(),
                |k| format!("### `controller.kind = \"{k}\"`"),
            );
            s.push_str(&format!(
                "\n{head}\n\n| field | type | what it is |\n|---|---|---|\n"
            ));
        }
        s.push_str(&format!(
            "| `{}` | {} | {} |\n",
            f.name,
            f.json_type.replace('|', "or"),
            f.description.replace('|', "\\|")
        ));
    }
    s
}

impl Summary {
    /// A summary with the clock filled in and no kind's section yet (each kind's law fills
    /// in its own).
    #[must_use]
    pub fn timed(simulated_s: f64, wall_s: f64, out: Option<&Path>, interrupted: bool) -> Self {
        Self {
            kind: String::new(),
            simulated_s,
            wall_s,
            real_time_factor: if wall_s > 0.0 {
                simulated_s / wall_s
            } else {
                0.0
            },
            safety_events: 0,
            safety_state: "normal".to_string(),
            stopped_at_s: None,
            rest_after_stop_s: None,
            peak_joint_speed_rad_per_s: None,
            peak_tcp_speed_m_per_s: 0.0,
            time_limited_s: 0.0,
            worst_stopping_time_s: None,
            worst_stopping_distance_m: None,
            limits_changed: Vec::new(),
            sensor_tare_n: None,
            peak_sensor_drift_n: None,
            reflex_peak_nm: None,
            messages: std::collections::BTreeMap::new(),
            log: out.map(|p| p.display().to_string()),
            figures: Vec::new(),
            interrupted,
            section: Section::None,
            robot: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::fields;

    /// The summary's doc comments are its schema: each field says what it is, a number its
    /// unit in brackets, a field that can be null when it is (or is "Its …" of the one above).
    #[test]
    fn every_field_says_its_unit_and_when_it_is_none() {
        let f = fields();
        assert!(f.len() > 80, "{}", f.len());
        for x in &f {
            let d = &x.description;
            let inherits = d.starts_with("Its ") || d.starts_with("And ");
            assert!(!d.is_empty(), "{x:?}");
            if x.json_type.ends_with("| null") && !inherits {
                assert!(d.contains("None"), "{}: {d}", x.name);
            }
            if (x.json_type.starts_with("number") || x.json_type.starts_with("integer"))
                && !inherits
            {
                assert!(d.contains('['), "{} has no unit: {d}", x.name);
            }
        }
        // every kind has its section, after the common fields
        for k in crate::kinds::KINDS {
            assert!(f.iter().any(|x| x.kind == Some(k.name)), "{}", k.name);
        }
        assert!(f
            .iter()
            .any(|x| x.name == "robot.packages" && x.kind.is_none()));
    }
}
