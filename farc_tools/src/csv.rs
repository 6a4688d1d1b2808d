//! CSV time series: one row per control period, a header naming each column.
//!
//! Columns: `t, q_1..q_n, qd_1..qd_n, q_ref_1..q_ref_n, qd_ref_1..qd_ref_n, tau_1..tau_n,
//! ee_x, ee_y, ee_ref_x, ee_ref_y, base_x, base_y, base_theta, mode, delta, s,
//! adaptive_max` (units: s, rad, rad/s, N m, m; `mode` is `ground` or `space`).
//! Floats are written in their shortest round-trip form by `zmij` (Schubfach; decimal
//! notation, or `1.5e-7` / `3.4e+35` when the exponent is large; `NaN`, `inf`, `-inf` as
//! `std::fmt`): parsing a field gives back the exact `f64`, and the file is deterministic.
//! Each row is formatted into one reused buffer and written with a single `write_all`
//! (formatting with `std::fmt` cost ~40 % of `farc_offline run`; docs/benchmarks/2026-12-18-offline-output.md).

use std::io::{self, Write};

use closed_loop::runner::Row;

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
    line: Vec<u8>,
    float: zmij::Buffer,
}

impl<W: Write> CsvWriter<W> {
    pub fn new(mut out: W, n: usize) -> io::Result<Self> {
        writeln!(out, "{}", header(n).join(","))?;
        Ok(CsvWriter {
            out,
            line: Vec::with_capacity(64 * (5 * n + 12)),
            float: zmij::Buffer::new(),
        })
    }

    pub fn write(&mut self, r: &Row) -> io::Result<()> {
        self.line.clear();
        let (line, float) = (&mut self.line, &mut self.float);
        let mut put = |v: f64| {
            line.extend_from_slice(float.format(v).as_bytes());
            line.push(b',');
        };
        put(r.t);
        r.q.iter()
            .chain(&r.qd)
            .chain(&r.q_ref)
            .chain(&r.qd_ref)
            .chain(&r.tau)
            .chain(&r.ee)
            .chain(&r.ee_ref)
            .chain(&r.base)
            .for_each(|&v| put(v));
        line.extend_from_slice(r.mode.as_str().as_bytes());
        for v in [r.delta, r.s, r.adaptive_max] {
            line.push(b',');
            line.extend_from_slice(float.format(v).as_bytes());
        }
        line.push(b'\n');
        self.out.write_all(line)
    }

    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use farc_controller::AdaptiveNorms;
    use plant_sim::Mode;

    /// Every field of a written row parses back to the exact f64 it came from, including
    /// values whose shortest form needs an exponent, subnormals, signed zeros and the
    /// non-finite values; `mode` is its name.
    #[test]
    fn every_written_float_parses_back_to_the_exact_f64() {
        let awkward = [
            0.0,
            -0.0,
            1.0,
            0.1 + 0.2,
            -1.0 / 3.0,
            1e-7,
            2.9802322387695312e-8,
            5e-324,
            f64::MIN_POSITIVE,
            f64::MAX,
            -f64::MAX,
            1e16,
            123_456_789.123_456_79,
            std::f64::consts::PI * 1e300,
            f64::EPSILON,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            // xorshift: arbitrary bit patterns, i.e. every exponent.
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            f64::from_bits(x)
        };
        let mut values: Vec<f64> = awkward.to_vec();
        values.extend((0..20_000).map(|_| next()).filter(|v| !v.is_nan()));
        let n = 3;
        let per_row = 1 + 5 * n + 7 + 3;
        let mut w = CsvWriter::new(Vec::new(), n).unwrap();
        let mut rows = Vec::new();
        for (k, chunk) in values.chunks_exact(per_row).enumerate() {
            let v = |i: usize| chunk[i];
            let vs = |from: usize| chunk[from..from + n].to_vec();
            let row = Row {
                t: v(0),
                q: vs(1),
                qd: vs(1 + n),
                q_ref: vs(1 + 2 * n),
                qd_ref: vs(1 + 3 * n),
                tau: vs(1 + 4 * n),
                ee: [v(1 + 5 * n), v(2 + 5 * n)],
                ee_ref: [v(3 + 5 * n), v(4 + 5 * n)],
                base: [v(5 + 5 * n), v(6 + 5 * n), v(7 + 5 * n)],
                mode: if k % 2 == 0 {
                    Mode::Ground
                } else {
                    Mode::Space
                },
                delta: v(8 + 5 * n),
                s: v(9 + 5 * n),
                adaptive_max: v(10 + 5 * n),
                adaptive: AdaptiveNorms::default(),
                analysis: None,
            };
            w.write(&row).unwrap();
            rows.push((row, chunk.to_vec()));
        }
        assert!(rows.len() > 500);
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        let mut lines = text.lines();
        let head = lines.next().unwrap();
        let mode_col = head.split(',').position(|c| c == "mode").unwrap();
        let mut count = 0;
        for (line, (row, expected)) in lines.zip(&rows) {
            let fields: Vec<&str> = line.split(',').collect();
            assert_eq!(fields.len(), header(n).len(), "{line}");
            assert_eq!(fields[mode_col], row.mode.as_str());
            let parsed: Vec<f64> = fields
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != mode_col)
                .map(|(_, f)| f.parse::<f64>().unwrap())
                .collect();
            assert_eq!(parsed.len(), expected.len());
            for (p, e) in parsed.iter().zip(expected) {
                assert_eq!(p.to_bits(), e.to_bits(), "{p} written for {e:e}");
            }
            count += 1;
        }
        assert_eq!(count, rows.len());
    }

    /// A run's CSV read back gives every row's values exactly (noise, a switch and a torque
    /// limit, so every column moves).
    #[test]
    fn a_runs_csv_parses_back_to_its_rows_exactly() {
        use closed_loop::cases::Named;
        use closed_loop::runner::{Noise, Scenario, Schedule, run};
        let mut sc = Scenario::paper(Schedule::GroundThenSpace { switch_at: 0.5 });
        sc.duration = 1.0;
        sc.noise = Some(Noise {
            q_std: 1e-4,
            qd_std: 1e-3,
            seed: 2,
        });
        let (_, rows) = run(&sc, &Named::Farc.spec(Some(200.0))).unwrap();
        let mut w = CsvWriter::new(Vec::new(), 2).unwrap();
        rows.iter().for_each(|r| w.write(r).unwrap());
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), header(2).join(","));
        let mut count = 0;
        for (line, r) in lines.zip(&rows) {
            let f: Vec<&str> = line.split(',').collect();
            let x = |i: usize| f[i].parse::<f64>().unwrap().to_bits();
            let mut expected: Vec<f64> = vec![r.t];
            for v in [&r.q, &r.qd, &r.q_ref, &r.qd_ref, &r.tau] {
                expected.extend(v.iter());
            }
            expected.extend(r.ee.iter().chain(&r.ee_ref).chain(&r.base));
            for (i, e) in expected.iter().enumerate() {
                assert_eq!(x(i), e.to_bits(), "column {i} of {line}");
            }
            let m = expected.len();
            assert_eq!(f[m], r.mode.as_str());
            for (i, e) in [r.delta, r.s, r.adaptive_max].iter().enumerate() {
                assert_eq!(x(m + 1 + i), e.to_bits(), "column {} of {line}", m + 1 + i);
            }
            count += 1;
        }
        assert_eq!(count, rows.len());
        assert!(text.contains(",space,") && text.contains(",ground,"));
    }

    /// The non-finite values are spelled as `std::fmt` spells them (a diverged run's last
    /// rows stay readable), and a plain value has no exponent.
    #[test]
    fn non_finite_and_plain_values_are_spelled_as_std_fmt() {
        let mut b = zmij::Buffer::new();
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(b.format(v), format!("{v}"));
        }
        assert_eq!(b.format(0.001), "0.001");
        assert_eq!(b.format(-1.2569), "-1.2569");
    }
}
