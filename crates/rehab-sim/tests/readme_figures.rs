//! The documented figures cannot drift (issue #29): the scenario table and the case-study
//! table of `docs/sessions.md` (moved there from the README, issue #28) are the output of
//! `rehab-sim report`, and this test fails when the copy differs from what the code computes
//! now, at the printed digits. To refresh them: `cargo run --release -p rehab-sim -- report`,
//! and paste each table between its markers.
#![allow(clippy::unwrap_used, missing_docs)]

fn block<'a>(readme: &'a str, name: &str) -> &'a str {
    let open = format!("<!-- rehab-sim report: {name} ");
    let start = readme
        .find(&open)
        .unwrap_or_else(|| panic!("no {name} block in docs/sessions.md"));
    let body = &readme[start..];
    let body = &body[body.find('\n').unwrap() + 1..];
    &body[..body.find("<!-- end of rehab-sim report -->").unwrap()]
}

#[test]
fn the_readme_tables_are_the_reports_output() {
    let root = format!("{}/../..", env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(format!("{root}/docs/sessions.md")).unwrap();
    let cs = rehab_sim::report::case_study_markdown().unwrap();
    assert_eq!(
        block(&readme, "case study"),
        cs,
        "docs/sessions.md's case-study table: refresh it from `rehab-sim report`"
    );
    let sc =
        rehab_sim::report::scenarios_markdown(std::path::Path::new(&format!("{root}/scenarios")))
            .unwrap();
    let got = block(&readme, "scenarios");
    for (a, b) in got.lines().zip(sc.lines()) {
        assert_eq!(
            a, b,
            "docs/sessions.md's scenario table differs: refresh it from `rehab-sim report`"
        );
    }
    assert_eq!(
        got.lines().count(),
        sc.lines().count(),
        "a scenario added or removed: refresh the table of docs/sessions.md"
    );
}

/// docs/summary.md's field tables are `rehab-sim fields --markdown` (issue #28: the summary's
/// schema written once, in its doc comments).
#[test]
fn the_summary_page_is_the_fields_output() {
    let root = format!("{}/../..", env!("CARGO_MANIFEST_DIR"));
    let page = std::fs::read_to_string(format!("{root}/docs/summary.md")).unwrap();
    let open = page.find("<!-- rehab-sim fields ").unwrap();
    let body = &page[open..];
    let body = &body[body.find('\n').unwrap() + 1..];
    let body = &body[..body.find("<!-- end of rehab-sim fields -->").unwrap()];
    assert_eq!(
        body,
        rehab_sim::summary::fields_markdown(),
        "docs/summary.md differs: paste `rehab-sim fields --markdown` between its markers"
    );
}
