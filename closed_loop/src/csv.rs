//! CSV time series: one row per control period, a header naming each column.
//!
//! Columns: `t, q_1..q_n, qd_1..qd_n, q_ref_1..q_ref_n, qd_ref_1..qd_ref_n, tau_1..tau_n,
//! ee_x, ee_y, ee_ref_x, ee_ref_y, base_x, base_y, base_theta, mode, delta, s,
//! adaptive_max` (units: s, rad, rad/s, N m, m; `mode` is `ground` or `space`).
//! Floats are written in Rust's shortest round-trip form, so the file is bit-exact and
//! deterministic.

use std::io::{self, Write};

use crate::runner::Row;

/// The header line's column names for `n` joints.
pub fn header(n: usize) -> Vec<String> {
    let mut cols = vec!["t".to_string()];
    for prefix in ["q", "qd", "q_ref", "qd_ref", "tau"] {
        cols.extend((1..=n).map(|i| format!("{prefix}_{i}")));
    }
    for c in [
        "ee_x",
        "ee_y",
        "ee_ref_x",
        "ee_ref_y",
        "base_x",
        "base_y",
        "base_theta",
        "mode",
        "delta",
        "s",
        "adaptive_max",
    ] {
        cols.push(c.to_string());
    }
    cols
}

/// Streams rows to a writer.
pub struct CsvWriter<W: Write> {
    out: W,
}

impl<W: Write> CsvWriter<W> {
    pub fn new(mut out: W, n: usize) -> io::Result<Self> {
        writeln!(out, "{}", header(n).join(","))?;
        Ok(CsvWriter { out })
    }

    pub fn write(&mut self, r: &Row) -> io::Result<()> {
        let o = &mut self.out;
        write!(o, "{}", r.t)?;
        for v in
            r.q.iter()
                .chain(&r.qd)
                .chain(&r.q_ref)
                .chain(&r.qd_ref)
                .chain(&r.tau)
        {
            write!(o, ",{v}")?;
        }
        for v in r.ee.iter().chain(&r.ee_ref).chain(&r.base) {
            write!(o, ",{v}")?;
        }
        writeln!(o, ",{},{},{},{}", r.mode, r.delta, r.s, r.adaptive_max)
    }

    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}
