//! Shared by the session tests: load a shipped scenario with `--set`-style overrides, run it.
#![allow(dead_code, clippy::unwrap_used)]

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use rehab_sim::scenario::Scenario;
use rehab_sim::session::{self, Summary};

/// `scenarios/<file>` with the overrides applied.
pub fn scenario(file: &str, sets: &[&str]) -> Scenario {
    let path = format!("{}/../../scenarios/{file}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap();
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
    let text = Scenario::apply_overrides(&text, &sets, &path).unwrap();
    Scenario::from_toml(&text, &path).unwrap()
}

/// Run `scenarios/<file>` with the overrides, without a log.
pub fn run(file: &str, sets: &[&str]) -> Summary {
    session::run(
        &scenario(file, sets),
        None,
        &Arc::new(AtomicBool::new(false)),
        &mut |_| {},
    )
    .unwrap()
}
