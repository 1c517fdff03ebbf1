//! The session kinds. Each is one file: a law, a load, its typed settings, the path and the
//! patients it takes, its builder for the one loop ([`crate::engine`]) and its summary
//! section, behind the [`Kind`] trait. The table at the foot of this file ([`kinds!`])
//! registers them: `controller.kind`'s serde enum ([`ControllerCfg`]), the summary's
//! sections ([`Section`]), the field refusals and the per-type errors ([`KINDS`]) all come
//! from it. Adding a kind is its file and one line of the table. None has a loop of its own,
//! and none imports the scenario or the session (they see a [`Setup`], never the TOML).
//!
//! Each line of the table is `module::Type => "controller.kind" Variant`: it declares the
//! module, and `rehab-sim kinds` lists what each one is ([`Kind::ABOUT`]). [`plant`] is
//! what they share: the world, the clock, the sensor, the servo, the limits.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_aux::serde_introspection::serde_introspect;

use crate::engine::Session;
use crate::error::SimError;
use crate::limits::KindLimits;
use crate::patient::PatientKind;
use crate::setup::{PathCfg, Refused, Setup};

pub mod plant;

/// A session kind: what it reads, what it accepts, how it is built and what it reports.
pub trait Kind {
    /// `[controller]` less `kind` (serde reads it with `deny_unknown_fields`; its
    /// `Default` is the preset).
    type Settings: Serialize + DeserializeOwned + Default + Clone + std::fmt::Debug + PartialEq;
    /// The kind's section of the summary (flattened into it: named fields, None where a
    /// figure has nothing behind it).
    type Section: Serialize
        + schemars::JsonSchema
        + Clone
        + std::fmt::Debug
        + PartialEq
        + SectionText;
    /// One line: what the kind does, and after whom.
    const ABOUT: &'static str;
    /// The `path.kind` it runs on (None: it takes no `[path]`).
    const PATH: Option<&'static str> = None;
    /// What `path.kind` must be, in words (for the refusal).
    const PATH_RULE: &'static str;
    /// What `patient.kind` may be, in words (for the refusal of one [`Kind::accepts`]
    /// refuses).
    const PATIENT_RULE: &'static str =
        "any patient but \"moughamir\" (the subject of eq. 11 is the flexion's)";
    /// The `[arm]` fields it does not read.
    const ARM_UNUSED: &'static [&'static str] = &["lead_rad"];
    /// It takes `[guard]` (the Kovács–Stépán gain schedule).
    const TAKES_GUARD: bool = false;
    /// It takes this patient kind.
    fn accepts(p: PatientKind) -> bool {
        p != PatientKind::Moughamir
    }
    /// The `[patient]` fields it reads, of those patient kind `p` has.
    fn patient_fields(p: PatientKind) -> &'static [&'static str];
    /// The path when `[path]` is left out.
    fn default_path() -> Option<PathCfg> {
        None
    }
    /// Its settings' own check, and anything it requires of the rest.
    ///
    /// # Errors
    /// The field refused.
    fn validate(c: &Self::Settings, setup: &Setup) -> Result<(), Refused>;
    /// What it tightens of the patient's default limits ([`crate::limits`]).
    fn limits(setup: &Setup) -> KindLimits;
    /// The session: the plant, the clock, the sensor, the servo and the phases.
    ///
    /// # Errors
    /// A start out of reach, a plant or a clock refused.
    fn build(setup: &Setup, c: &Self::Settings) -> Result<Session, SimError>;
    /// Its summary section, from the session as the loop left it (its laws, downcast)
    /// after `simulated_s` [s].
    fn section(
        setup: &Setup,
        c: &Self::Settings,
        session: &Session,
        simulated_s: f64,
    ) -> Option<Self::Section>;
    /// `/reference/path`'s points [m] (none: no path to draw).
    fn path_points(setup: &Setup) -> Vec<[f64; 3]> {
        let _ = setup;
        Vec::new()
    }
    /// The figures the kind draws from its section beside the log at `log` (PNG), their
    /// paths (default: none).
    ///
    /// # Errors
    /// [`SimError::Figure`].
    fn figures(
        section: &Self::Section,
        log: &std::path::Path,
    ) -> Result<Vec<std::path::PathBuf>, SimError> {
        let _ = (section, log);
        Ok(Vec::new())
    }
    /// The teaching-in gain kp [s/kg] the link's analysis is about (None: not teaching-in).
    fn teaching_kp(c: &Self::Settings) -> Option<f64> {
        let _ = c;
        None
    }
}

/// How a section reads as text.
pub trait SectionText {
    /// The terminal's lines after a session.
    fn terminal(&self) -> Vec<String>;
    /// The report's short parts ([`crate::report`]).
    fn brief(&self) -> Vec<String>;
}

/// A kind as the scenario layer sees it before serde reads the table: by name.
#[derive(Debug, Clone, Copy)]
pub struct KindInfo {
    /// `controller.kind`.
    pub name: &'static str,
    /// [`Kind::ABOUT`].
    pub about: &'static str,
    /// [`Kind::PATH`].
    pub path: Option<&'static str>,
    /// [`Kind::PATH_RULE`].
    pub path_rule: &'static str,
    /// [`Kind::PATIENT_RULE`].
    pub patient_rule: &'static str,
    /// [`Kind::ARM_UNUSED`].
    pub arm_unused: &'static [&'static str],
    /// [`Kind::TAKES_GUARD`].
    pub takes_guard: bool,
    /// The settings' fields.
    pub fields: fn() -> &'static [&'static str],
    /// The settings read alone: serde's error, if any.
    pub read_error: fn(&toml::Table) -> Option<String>,
    /// [`Kind::accepts`].
    pub accepts: fn(PatientKind) -> bool,
    /// [`Kind::patient_fields`].
    pub patient_fields: fn(PatientKind) -> &'static [&'static str],
    /// The JSON schema of [`Kind::Section`], its doc comments as descriptions (the summary's
    /// fields, [`crate::summary::fields`]).
    pub section_schema: fn() -> schemars::Schema,
}

fn read_error<T: DeserializeOwned>(t: &toml::Table) -> Option<String> {
    toml::Value::Table(t.clone())
        .try_into::<T>()
        .err()
        .map(|e| e.to_string())
}

impl KindInfo {
    const fn of<K: Kind>(name: &'static str) -> Self {
        Self {
            name,
            about: K::ABOUT,
            path: K::PATH,
            path_rule: K::PATH_RULE,
            patient_rule: K::PATIENT_RULE,
            arm_unused: K::ARM_UNUSED,
            takes_guard: K::TAKES_GUARD,
            fields: serde_introspect::<K::Settings>,
            read_error: read_error::<K::Settings>,
            accepts: K::accepts,
            patient_fields: K::patient_fields,
            section_schema: section_schema::<K::Section>,
        }
    }
}

fn section_schema<T: schemars::JsonSchema>() -> schemars::Schema {
    schemars::schema_for!(T)
}

/// The kind named `name`.
#[must_use]
pub fn info(name: &str) -> Option<&'static KindInfo> {
    KINDS.iter().find(|k| k.name == name)
}

/// The kind names, as a refusal lists them.
#[must_use]
pub fn names() -> String {
    KINDS
        .iter()
        .map(|k| format!("{:?}", k.name))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The controller kind of a `[controller]` without one.
pub const DEFAULT_CONTROLLER: &str = "thesis-hybrid";

impl Default for ControllerCfg {
    fn default() -> Self {
        Self::ThesisHybrid(Default::default())
    }
}

impl Section {
    /// Teaching-in's section, on its own or as the first phase of a replay.
    #[must_use]
    pub const fn teaching_phase(&self) -> Option<&teaching::TeachingSummary> {
        match self {
            Self::KovacsStepan(t) => Some(t),
            Self::TeachReplay(r) => Some(&r.teaching),
            _ => None,
        }
    }
}

/// Registers the kinds: `module::Type => "controller.kind" Variant,` declares the module,
/// the variant of [`ControllerCfg`] and of [`Section`] (with its accessor, named after the
/// module), and the entry of [`KINDS`].
macro_rules! kinds {
    ($( $acc:ident :: $kty:ident => $name:literal $var:ident, )+) => {
        $(pub mod $acc;)+

        /// `[controller]`, by `kind` (default [`DEFAULT_CONTROLLER`]): each kind's own
        /// settings ([`Kind::Settings`]).
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(tag = "kind")]
        pub enum ControllerCfg {
            $(
                #[doc = concat!("`", $name, "`.")]
                #[serde(rename = $name)]
                $var(<$acc::$kty as Kind>::Settings),
            )+
        }

        /// The kind's section of the summary (flattened into it; `None` before a session
        /// has run).
        #[derive(Debug, Clone, PartialEq, Serialize, Default)]
        #[serde(untagged)]
        pub enum Section {
            /// No section.
            #[default]
            None,
            $(
                #[doc = concat!("`", $name, "`'s.")]
                $var(<$acc::$kty as Kind>::Section),
            )+
        }

        /// Every kind, in the table's order.
        pub static KINDS: &[KindInfo] = &[$(KindInfo::of::<$acc::$kty>($name),)+];

        impl Section {
            $(
                #[doc = concat!("`", $name, "`'s section.")]
                #[must_use]
                pub const fn $acc(&self) -> Option<&<$acc::$kty as Kind>::Section> {
                    match self {
                        Self::$var(s) => Some(s),
                        _ => None,
                    }
                }
            )+

            /// The terminal's lines.
            #[must_use]
            pub fn terminal(&self) -> Vec<String> {
                match self {
                    Self::None => Vec::new(),
                    $(Self::$var(s) => s.terminal(),)+
                }
            }

            /// [`Kind::figures`] of the kind whose section this is.
            ///
            /// # Errors
            /// [`SimError::Figure`].
            pub fn figures(
                &self,
                log: &std::path::Path,
            ) -> Result<Vec<std::path::PathBuf>, SimError> {
                match self {
                    Self::None => Ok(Vec::new()),
                    $(Self::$var(s) => <$acc::$kty as Kind>::figures(s, log),)+
                }
            }

            /// The report's parts.
            #[must_use]
            pub fn brief(&self) -> Vec<String> {
                match self {
                    Self::None => Vec::new(),
                    $(Self::$var(s) => s.brief(),)+
                }
            }
        }

        impl ControllerCfg {
            /// The kind's name.
            #[must_use]
            pub const fn name(&self) -> &'static str {
                match self {
                    $(Self::$var(_) => $name,)+
                }
            }

            /// The kind's entry in [`KINDS`].
            #[must_use]
            pub fn info(&self) -> &'static KindInfo {
                // the macro makes a variant and an entry of each line: the name is there
                let name = self.name();
                KINDS.iter().find(|k| k.name == name).unwrap_or(&KINDS[0])
            }

            /// [`Kind::validate`].
            ///
            /// # Errors
            /// The field refused.
            pub fn validate(&self, setup: &Setup) -> Result<(), Refused> {
                match self {
                    $(Self::$var(c) => <$acc::$kty as Kind>::validate(c, setup),)+
                }
            }

            /// [`Kind::build`].
            ///
            /// # Errors
            /// As the kind's.
            pub fn build(&self, setup: &Setup) -> Result<Session, SimError> {
                match self {
                    $(Self::$var(c) => <$acc::$kty as Kind>::build(setup, c),)+
                }
            }

            /// [`Kind::limits`].
            #[must_use]
            pub fn limits(&self, setup: &Setup) -> KindLimits {
                match self {
                    $(Self::$var(_) => <$acc::$kty as Kind>::limits(setup),)+
                }
            }

            /// [`Kind::section`].
            #[must_use]
            pub fn section(&self, setup: &Setup, session: &Session, simulated_s: f64) -> Section {
                match self {
                    $(Self::$var(c) => <$acc::$kty as Kind>::section(setup, c, session, simulated_s)
                        .map_or(Section::None, Section::$var),)+
                }
            }

            /// [`Kind::path_points`].
            #[must_use]
            pub fn path_points(&self, setup: &Setup) -> Vec<[f64; 3]> {
                match self {
                    $(Self::$var(_) => <$acc::$kty as Kind>::path_points(setup),)+
                }
            }

            /// [`Kind::default_path`].
            #[must_use]
            pub fn default_path(&self) -> Option<PathCfg> {
                match self {
                    $(Self::$var(_) => <$acc::$kty as Kind>::default_path(),)+
                }
            }

            /// [`Kind::teaching_kp`].
            #[must_use]
            pub fn teaching_kp(&self) -> Option<f64> {
                match self {
                    $(Self::$var(c) => <$acc::$kty as Kind>::teaching_kp(c),)+
                }
            }
        }
    };
}

kinds! {
    circle::Circle => "thesis-hybrid" ThesisHybrid,
    teaching::TeachingIn => "kovacs-stepan" KovacsStepan,
    flexion::Flexion => "moughamir" Moughamir,
    replay::TeachReplay => "teach-replay" TeachReplay,
    singular_pass::SingularPass => "singularity-robust" SingularityRobust,
    isometric::Isometric => "isometric" Isometric,
    sliding_hold::SlidingHold => "sliding-impedance" SlidingImpedance,
}

/// `x·scale` to `digits`, or "n/a" where the figure has nothing behind it.
#[must_use]
pub fn fig(x: Option<f64>, scale: f64, digits: usize) -> String {
    x.map_or_else(
        || "n/a".to_string(),
        |v| format!("{:.*}", digits, v * scale),
    )
}

/// The same with its unit (none on "n/a").
#[must_use]
pub fn fig_unit(x: Option<f64>, scale: f64, digits: usize, unit: &str) -> String {
    x.map_or_else(
        || "n/a".to_string(),
        |v| format!("{:.*} {unit}", digits, v * scale),
    )
}

/// The law of type `L` among a session's, if one has run.
#[must_use]
pub fn law<L: 'static>(session: &Session) -> Option<&L> {
    session.laws().find_map(|l| l.as_any().downcast_ref::<L>())
}

/// A session built in code with a path its kind does not take (a scenario that loads is
/// checked for it: [`crate::scenario::Scenario::from_toml`]).
#[must_use]
pub fn wrong_path(setup: &Setup, rule: &'static str) -> SimError {
    SimError::Scenario(crate::error::ScenarioError::Invalid {
        file: "<built in code>".to_string(),
        field: "path.kind".to_string(),
        value: setup
            .path
            .as_ref()
            .map_or("none", PathCfg::name)
            .to_string(),
        expected: rule,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each line of the table gives one variant and one entry, by the same name, and each
    /// kind's settings read from `kind` alone (their defaults are the presets).
    #[test]
    fn every_kind_reads_by_its_name_with_its_defaults() {
        for k in KINDS {
            let t: toml::Table = toml::from_str(&format!("kind = {:?}", k.name)).unwrap();
            let c: ControllerCfg = toml::Value::Table(t).try_into().unwrap();
            assert_eq!(c.name(), k.name);
            assert_eq!(c.info().name, k.name);
            assert_eq!(info(k.name).map(|i| i.name), Some(k.name));
            assert!(!k.about.is_empty() && !k.path_rule.is_empty());
        }
        assert!(info("no-such-kind").is_none());
        assert_eq!(ControllerCfg::default().name(), DEFAULT_CONTROLLER);
    }
}
