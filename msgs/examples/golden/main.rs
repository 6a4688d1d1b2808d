//! Golden CDR cases for the comparison with rclpy
//! (`tests/python/test_golden_cdr.py`).
//!
//! ```text
//! golden [encode]   one JSON line per case on stdout:
//!                   {"case": "...", "type": "sensor_msgs/msg/JointState", "hex": "000100..."}
//! golden decode     reads lines "CASE HEX" from stdin (bytes serialized by
//!                   someone else, e.g. rclpy), decodes each with msgs::from_cdr
//!                   as the case's type and compares with the case's value;
//!                   prints {"case": "...", "ok": true|false, "error": "..."} per
//!                   line and exits 1 if any line failed.
//! ```

mod cases;

use std::io::{self, BufRead, Write};
use std::process::ExitCode;

fn to_hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn from_hex(s: &str) -> Result<Vec<u8>, String> {
    if !s.len().is_multiple_of(2) {
        return Err(format!("odd number of hex digits ({})", s.len()));
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).map_err(|e| format!("bad hex at {i}: {e}")))
        .collect()
}

/// Minimal JSON string quoting (the cases' names and our error texts).
fn json_str(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

fn encode() -> ExitCode {
    let mut out = io::stdout().lock();
    for c in cases::cases() {
        let line = format!(
            "{{\"case\": {}, \"type\": {}, \"hex\": \"{}\"}}",
            json_str(c.name()),
            json_str(c.type_name()),
            to_hex(&c.encode())
        );
        if writeln!(out, "{line}").is_err() {
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}

fn decode() -> ExitCode {
    let all = cases::cases();
    let mut failed = false;
    let mut out = io::stdout().lock();
    for line in io::stdin().lock().lines() {
        let line = match line {
            Ok(l) => l,
            Err(e) => {
                eprintln!("golden decode: cannot read stdin: {e}");
                return ExitCode::FAILURE;
            }
        };
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let (name, hex) = line.split_once(' ').unwrap_or((line, ""));
        let result = match all.iter().find(|c| c.name() == name) {
            None => Err("unknown case".to_string()),
            Some(c) => from_hex(hex.trim()).and_then(|bytes| c.check_decode(&bytes)),
        };
        let line = match &result {
            Ok(()) => format!("{{\"case\": {}, \"ok\": true}}", json_str(name)),
            Err(e) => {
                failed = true;
                format!(
                    "{{\"case\": {}, \"ok\": false, \"error\": {}}}",
                    json_str(name),
                    json_str(e)
                )
            }
        };
        if writeln!(out, "{line}").is_err() {
            return ExitCode::FAILURE;
        }
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>()
        .as_slice()
    {
        [] | ["encode"] => encode(),
        ["decode"] => decode(),
        _ => {
            eprintln!(
                "usage: golden [encode | decode]  (decode reads \"CASE HEX\" lines from stdin)"
            );
            ExitCode::from(2)
        }
    }
}
