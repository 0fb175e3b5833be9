//! The preview page in a headless browser: `scripts/preview-test.sh` starts the server, opens
//! `GET /` with two skies set through the URL hash, and checks that each preview loads and that
//! the two screenshots differ. Where Chromium is absent and cannot be installed, the script
//! exits 77 and this test says SKIPPED instead of failing.

use std::process::Command;

#[test]
fn the_preview_page_shows_a_different_sky_for_a_different_slider() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/preview-test.sh");
    let out = Command::new("bash")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_skyserve"))
        .output()
        .expect("run scripts/preview-test.sh");
    let log = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(0) => {}
        Some(77) => {
            eprintln!(
                "SKIPPED: the preview test needs Chromium, which could not be installed:\n{log}"
            );
        }
        code => panic!("preview test failed ({code:?}):\n{log}"),
    }
}
