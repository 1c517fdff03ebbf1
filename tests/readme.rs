//! The README's first Rust example is `examples/first_steps.rs`, which `cargo test` compiles
//! (issue #28: every command and example the docs show is run by a test).
#![allow(clippy::unwrap_used, missing_docs)]

#[test]
fn the_readme_rust_example_is_the_compiled_one() {
    let root = env!("CARGO_MANIFEST_DIR");
    let readme = std::fs::read_to_string(format!("{root}/README.md")).unwrap();
    let start = readme.find("```rust\n").unwrap() + "```rust\n".len();
    let block = &readme[start..];
    let block = &block[..block.find("```").unwrap()];
    let file = std::fs::read_to_string(format!("{root}/examples/first_steps.rs")).unwrap();
    assert_eq!(
        block, file,
        "README.md's Rust example differs from examples/first_steps.rs"
    );
}
