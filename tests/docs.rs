//! Every command line of README.md and docs/*.md that needs no autopilot, run against the
//! binary (the block conventions: tests/common/docs.rs); those that need ArduPilot or PX4 run in
//! the interop group (tests/interop.rs). One test per page, so that a failure names its page;
//! a page added to docs/ without a test here fails `every_page_is_run`.

mod common;
use common::*;
#[path = "common/docs.rs"]
mod docs_runner;
use docs_runner::{blocks, commands, run_page, Kind, Needs, KNOWN_INFO, PAGES};

#[test]
fn every_page_is_run_and_every_block_says_how() {
    let mut pages: Vec<String> = std::fs::read_dir(repo().join("docs"))
        .unwrap()
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            name.ends_with(".md").then(|| format!("docs/{name}"))
        })
        .collect();
    pages.push("README.md".into());
    for p in &pages {
        assert!(
            PAGES.contains(&p.as_str()),
            "{p} is not in tests/common/docs.rs's PAGES, nor tested here"
        );
    }
    for page in PAGES {
        for b in blocks(&repo().join(page)) {
            assert!(
                KNOWN_INFO.contains(&b.info.as_str()),
                "{}:{}: a fenced block says how it runs (`sh`, `sh server`, `sh ardupilot`, `console`, `text`, … : tests/common/docs.rs), not `{}`",
                b.file,
                b.line,
                b.info
            );
            // A command that starts an autopilot is marked as needing it.
            if b.needs == Needs::Nothing && matches!(b.kind, Kind::Script | Kind::Server) {
                for c in commands(&b.text) {
                    let launches =
                        c.contains("marine-sitl launch") && !c.contains("--autopilot none");
                    let autopilot = [
                        "ardusub",
                        "ardurover",
                        "bin/px4",
                        "ARDUPILOT_DIR",
                        "PX4_BUILD_DIR",
                    ]
                    .iter()
                    .any(|w| c.contains(w));
                    assert!(
                        !launches && !autopilot,
                        "{}:{}: `{c}` needs an autopilot: mark the block `sh ardupilot` or `sh px4`",
                        b.file,
                        b.line
                    );
                }
            }
        }
    }
}

#[test]
fn readme_is_a_newcomers_page() {
    let text = std::fs::read_to_string(repo().join("README.md")).unwrap();
    let lines = text.lines().count();
    assert!(
        lines <= 200,
        "README.md has {lines} lines: the guide goes in docs/"
    );
    // Its map names every chapter.
    for page in PAGES.iter().filter(|p| p.starts_with("docs/")) {
        assert!(
            text.contains(&format!("]({page})")),
            "README.md's map has no link to {page}"
        );
    }
}

/// Relative links between the pages, and the images they show, exist.
#[test]
fn links_between_pages_and_images_exist() {
    for page in PAGES {
        let path = repo().join(page);
        let text = std::fs::read_to_string(&path).unwrap();
        let dir = path.parent().unwrap();
        for (i, _) in text.match_indices("](") {
            let rest = &text[i + 2..];
            let Some(end) = rest.find(')') else { continue };
            let target = &rest[..end];
            if target.starts_with("http") || target.starts_with('#') || target.contains(' ') {
                continue;
            }
            let file = target.split('#').next().unwrap();
            assert!(
                dir.join(file).exists(),
                "{page}: the link `{target}` goes nowhere"
            );
        }
    }
}

/// Runs a page's blocks that need no autopilot: as many as the page has (so that a block whose
/// tag changed by mistake is noticed), or none where it has none.
macro_rules! page_test {
    ($name:ident, $page:expr, $blocks:expr) => {
        #[test]
        fn $name() {
            let ran: usize = run_page($page, Needs::Nothing);
            let expected: usize = $blocks;
            let skipped = !docs_runner::python_tools();
            assert!(
                ran == expected || (skipped && ran < expected),
                "{}: {ran} blocks ran, {} expected",
                $page,
                $blocks
            );
        }
    };
}

page_test!(readme, "README.md", 1);
page_test!(getting_started, "docs/getting-started.md", 1);
page_test!(launch, "docs/launch.md", 1);
page_test!(vehicles, "docs/vehicles.md", 3);
page_test!(ardupilot, "docs/ardupilot.md", 0);
page_test!(px4, "docs/px4.md", 3);
page_test!(scripts, "docs/scripts.md", 2);
page_test!(seeing, "docs/seeing.md", 4);
page_test!(sea_and_faults, "docs/sea-and-faults.md", 2);
page_test!(navigation, "docs/navigation.md", 0);
page_test!(tether, "docs/tether.md", 2);
page_test!(fleets, "docs/fleets.md", 6);
page_test!(speed, "docs/speed.md", 1);
page_test!(robustness, "docs/robustness.md", 2);
page_test!(campaigns, "docs/campaigns.md", 2);
page_test!(signing, "docs/signing.md", 3);
page_test!(physics, "docs/physics.md", 0);
page_test!(protocols, "docs/protocols.md", 0);
