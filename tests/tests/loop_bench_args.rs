//! Claim: `loop_bench` answers `--help` and rejects bad arguments with a usage message and
//! exit code 2, before it starts any node or DDS participant (it used to panic).

use std::process::Command;

fn loop_bench(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_loop_bench"))
        .args(args)
        .output()
        .expect("run loop_bench");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn help_prints_usage_and_exits_0() {
    let (code, stdout, _) = loop_bench(&["--help"]);
    assert_eq!(code, Some(0));
    assert!(stdout.starts_with("usage: loop_bench"), "{stdout}");
}

#[test]
fn bad_arguments_are_usage_errors_not_panics() {
    for (args, expect) in [
        (
            &["--seconds", "abc"][..],
            "--seconds \"abc\": expected a positive number",
        ),
        (
            &["--rate", "-5"][..],
            "--rate \"-5\": expected a positive number",
        ),
        (
            &["--rate", "NaN"][..],
            "--rate \"NaN\": expected a positive number",
        ),
        (&["--seconds"][..], "--seconds needs a value"),
        (&["--frobnicate", "1"][..], "unknown argument --frobnicate"),
        (&["--phases", "closed,warp"][..], "unknown phase \"warp\""),
    ] {
        let (code, stdout, stderr) = loop_bench(args);
        assert_eq!(code, Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(expect), "{args:?}: {stderr}");
        assert!(stderr.contains("usage: loop_bench"), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(stdout.is_empty(), "{args:?} started a run: {stdout}");
    }
}
