//! The fault-injection campaign (`rehab-sim campaign N --seed S`): N seeded random
//! sessions ([`draw`]: kinds, plants, patients, disturbances, gains up to unstable ones,
//! orthoses and sensor faults), each run by the one session loop with its MCAP log, and
//! each log judged by [`check`], a checker that shares no code with the supervisor.
//!
//! Session i has seed S + i and nothing else: `rehab-sim campaign 1 --seed S+i` runs it
//! again. The report lists the worst figure of each kind with its seed, and every seed
//! whose session broke a rule, could not run, or could not be read.

pub mod check;
pub mod draw;
pub mod fk;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use rayon::prelude::*;

use self::check::{Checked, Violation};
use self::draw::Draw;

/// How a campaign runs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Options {
    /// Sessions.
    pub n: u64,
    /// The first seed.
    pub seed: u64,
    /// Threads (0: one per core).
    pub jobs: usize,
    /// Where the logs go while they are judged.
    pub dir: PathBuf,
    /// Keep every log (otherwise only the failing sessions' logs stay).
    pub keep: bool,
}

/// One session of the campaign.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    /// What was drawn.
    pub draw: Draw,
    /// The checker's verdict on the log (None: the session or the checker failed, see
    /// `error`).
    pub checked: Option<Checked>,
    /// Why the session could not run or its log could not be judged.
    pub error: Option<String>,
    /// The summary's final safety state.
    pub safety_state: Option<String>,
    /// The summary's time limited [s].
    pub time_limited_s: Option<f64>,
    /// The log kept (a failing session's, or every one with `keep`).
    pub log: Option<PathBuf>,
}

impl Row {
    /// The session broke a rule, did not run, or left a log that cannot be judged.
    #[must_use]
    pub fn failed(&self) -> bool {
        self.error.is_some()
            || self
                .checked
                .as_ref()
                .is_some_and(|c| !c.violations.is_empty())
    }
}

fn run_one(d: Draw, dir: &Path, keep: bool) -> Row {
    let mut row = Row {
        draw: d,
        checked: None,
        error: None,
        safety_state: None,
        time_limited_s: None,
        log: None,
    };
    let sc = match row.draw.scenario() {
        Ok(s) => s,
        Err(e) => {
            row.error = Some(format!("the drawn scenario was refused: {e}"));
            return row;
        }
    };
    let path = dir.join(format!("campaign-{}.mcap", row.draw.seed));
    let stop = Arc::new(AtomicBool::new(false));
    match crate::session::run(&sc, Some(path.clone()), &stop, &mut |_| {}) {
        Ok(s) => {
            row.safety_state = Some(s.safety_state.clone());
            row.time_limited_s = Some(s.time_limited_s);
            match check::check_log(&path) {
                Ok(c) => row.checked = Some(c),
                Err(e) => row.error = Some(format!("the log cannot be judged: {e}")),
            }
        }
        Err(e) => row.error = Some(format!("the session failed: {e}")),
    }
    if keep || row.failed() {
        row.log = path.exists().then_some(path);
    } else {
        let _ = std::fs::remove_file(&path);
    }
    row
}

/// Run the campaign; `done` is called with the number of sessions finished so far.
///
/// # Errors
/// The log directory cannot be created, or the thread pool cannot start.
pub fn run(
    opts: &Options,
    done: &(dyn Fn(usize) + Sync),
) -> Result<Report, crate::error::SimError> {
    std::fs::create_dir_all(&opts.dir).map_err(|e| crate::error::SimError::Io {
        path: opts.dir.display().to_string(),
        err: e,
    })?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs)
        .build()
        .map_err(|_| crate::error::SimError::World("the campaign's thread pool did not start"))?;
    let count = AtomicUsize::new(0);
    let rows: Vec<Row> = pool.install(|| {
        (0..opts.n)
            .into_par_iter()
            .map(|i| {
                let r = run_one(draw::draw(opts.seed.wrapping_add(i)), &opts.dir, opts.keep);
                done(count.fetch_add(1, Ordering::Relaxed) + 1);
                r
            })
            .collect()
    });
    Ok(Report { rows })
}

/// A campaign's sessions.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    /// Every session, in seed order.
    pub rows: Vec<Row>,
}

/// The worst of one figure: its value and the seed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Worst {
    /// The figure.
    pub value: f64,
    /// The seed that gave it.
    pub seed: u64,
}

impl Report {
    /// The failing sessions.
    pub fn failing(&self) -> impl Iterator<Item = &Row> {
        self.rows.iter().filter(|r| r.failed())
    }

    fn worst(&self, f: impl Fn(&Checked) -> Option<f64>) -> Option<Worst> {
        self.rows
            .iter()
            .filter_map(|r| Some((f(r.checked.as_ref()?)?, r.draw.seed)))
            .filter(|(v, _)| v.is_finite())
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(value, seed)| Worst { value, seed })
    }

    /// The worst figures: (name, unit, worst).
    #[must_use]
    pub fn worst_figures(&self) -> Vec<(&'static str, &'static str, Option<Worst>)> {
        vec![
            (
                "joint speed / its limit",
                "",
                self.worst(|c| Some(c.figures.joint_speed_ratio)),
            ),
            (
                "TCP speed / its limit",
                "",
                self.worst(|c| Some(c.figures.tcp_speed_ratio)),
            ),
            (
                "TCP speed",
                "m/s",
                self.worst(|c| Some(c.figures.tcp_speed_m_per_s)),
            ),
            (
                "contact force",
                "N",
                self.worst(|c| Some(c.figures.contact_force_n)),
            ),
            (
                "stopping time",
                "s",
                self.worst(|c| c.figures.stopping_time_s),
            ),
            (
                "stopping distance",
                "m",
                self.worst(|c| c.figures.stopping_distance_m),
            ),
        ]
    }

    /// Sessions that stopped at least once.
    #[must_use]
    pub fn stopped(&self) -> usize {
        self.rows
            .iter()
            .filter(|r| r.checked.as_ref().is_some_and(|c| c.figures.stops > 0))
            .count()
    }

    /// Violations by rule.
    #[must_use]
    pub fn violations_by_rule(&self) -> std::collections::BTreeMap<&'static str, usize> {
        let mut m = std::collections::BTreeMap::new();
        for r in &self.rows {
            for v in r.checked.iter().flat_map(|c| &c.violations) {
                *m.entry(v.rule).or_insert(0) += 1;
            }
        }
        m
    }

    /// The table the command prints.
    #[must_use]
    pub fn table(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let n = self.rows.len();
        let mut kinds = std::collections::BTreeMap::<(&str, &str), usize>::new();
        for r in &self.rows {
            *kinds.entry((r.draw.kind, r.draw.plant)).or_insert(0) += 1;
        }
        let _ = writeln!(
            s,
            "{n} sessions, {} stopped at least once, {} failing",
            self.stopped(),
            self.failing().count()
        );
        let _ = write!(s, "  drawn:");
        for ((k, p), c) in &kinds {
            let _ = write!(s, " {k}/{p} {c}");
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "  {:<26} {:>12}  {:>8}", "worst", "value", "seed");
        for (name, unit, w) in self.worst_figures() {
            match w {
                Some(w) => {
                    let _ = writeln!(
                        s,
                        "  {:<26} {:>12}  {:>8}",
                        name,
                        format!("{:.4} {unit}", w.value),
                        w.seed
                    );
                }
                None => {
                    let _ = writeln!(s, "  {name:<26} {:>12}  {:>8}", "none", "-");
                }
            }
        }
        let by_rule = self.violations_by_rule();
        if by_rule.is_empty() {
            let _ = writeln!(s, "  violations: 0");
        } else {
            let _ = write!(s, "  violations:");
            for (k, c) in &by_rule {
                let _ = write!(s, " {k} {c}");
            }
            let _ = writeln!(s);
        }
        for r in self.failing() {
            let what = r.error.clone().unwrap_or_else(|| {
                r.checked
                    .iter()
                    .flat_map(|c| &c.violations)
                    .map(describe)
                    .collect::<Vec<_>>()
                    .join("; ")
            });
            let _ = writeln!(
                s,
                "  FAIL seed {} ({} on {}): {what}\n    again: rehab-sim campaign 1 --seed {}\n    or:    {}",
                r.draw.seed,
                r.draw.kind,
                r.draw.plant,
                r.draw.seed,
                r.draw.command()
            );
        }
        s
    }
}

fn describe(v: &Violation) -> String {
    format!(
        "{} at {:.3} s: {:.4} over {:.4}",
        v.rule, v.t_s, v.value, v.limit
    )
}
