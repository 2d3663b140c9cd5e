//! `docs/cli.md` is the CLI's own help rendered as Markdown (`gpo help-markdown`), so the reference cannot drift from the commands.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod support;

#[test]
fn cli_reference_is_current() {
    let (code, text, err) = support::gpo(&["help-markdown"]);
    assert_eq!(code, 0, "{err}");
    let path = support::root().join("docs/cli.md");
    if support::update_golden() {
        std::fs::write(&path, &text).unwrap();
        return;
    }
    let golden = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        golden == text,
        "docs/cli.md is stale: regenerate with `UPDATE_GOLDEN=1 cargo test --test cli_reference`"
    );
    // Every subcommand (hidden ones aside) has a section.
    for cmd in [
        "pipeline",
        "train",
        "config",
        "eval",
        "rollout",
        "export",
        "verify replay",
        "verify bounds",
        "sweep",
        "report",
        "tasks",
        "algos",
    ] {
        assert!(text.contains(&format!("## `gpo {cmd}`")), "{cmd}");
    }
    assert!(
        !text.contains("## `gpo help-markdown`"),
        "hidden commands stay out"
    );
}
