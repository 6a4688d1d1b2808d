//! What the output of `farc_offline run` costs: the 10 s ground FARC scenario bare, with
//! the CSV file, with the bag, with both (`output_10s`). Figures and their reading:
//! `BENCHMARKS.md`, `docs/benchmarks/2026-12-18-offline-output.md`.
//!
//! `cargo bench -p farc_tools --bench output`

use std::hint::black_box;
use std::time::{Duration, Instant};

use closed_loop::cases::Named;
use closed_loop::runner::{Scenario, Schedule, run_with};
use criterion::{Criterion, criterion_group, criterion_main};

/// The 10 s ground FARC scenario with the output of `farc_offline run`: bare (rows
/// dropped), the CSV file (`CsvWriter` into a `BufWriter<File>`), the MCAP bag
/// (`BagRecorder`, closed), and both with the metrics, as the command does. Files go to the
/// temporary directory; the previous run's files are removed outside the timed region. `csv_std_fmt`
/// is the CSV as written before issue 14 (`write!` with `std::fmt`), for comparison.
fn output(c: &mut Criterion) {
    use closed_loop::MetricsAcc;
    use farc_tools::bag::BagRecorder;
    use farc_tools::csv::CsvWriter;
    use std::fs::File;
    use std::io::BufWriter;
    let mut g = c.benchmark_group("output_10s");
    g.sample_size(20);
    g.measurement_time(Duration::from_secs(15));
    let sc = Scenario::paper(Schedule::Ground);
    let spec = Named::Farc.spec(None);
    let dir = std::env::temp_dir().join(format!("farc_output_bench_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    let csv_path = dir.join("run.csv");
    let bag_dir = dir.join("bag");
    let std_fmt = |o: &mut BufWriter<File>, r: &closed_loop::Row| -> std::io::Result<()> {
        use std::io::Write;
        write!(o, "{}", r.t)?;
        for v in r.q.iter().chain(&r.qd).chain(&r.q_ref).chain(&r.qd_ref) {
            write!(o, ",{v}")?;
        }
        for v in r.tau.iter().chain(&r.ee).chain(&r.ee_ref).chain(&r.base) {
            write!(o, ",{v}")?;
        }
        writeln!(o, ",{},{},{},{}", r.mode, r.delta, r.s, r.adaptive_max)
    };
    let run_std_fmt = || -> Duration {
        let _ = std::fs::remove_file(&csv_path);
        let start = Instant::now();
        let mut o = BufWriter::new(File::create(&csv_path).expect("CSV file"));
        let s = run_with(&sc, &spec, |r| std_fmt(&mut o, r).expect("CSV row")).expect("runs");
        std::io::Write::flush(&mut o).expect("CSV flush");
        black_box(s.periods);
        start.elapsed()
    };
    let run = |csv: bool, bag: bool| -> Duration {
        let _ = std::fs::remove_dir_all(&bag_dir);
        let _ = std::fs::remove_file(&csv_path);
        let start = Instant::now();
        let mut w = csv.then(|| {
            let f = File::create(&csv_path).expect("CSV file");
            CsvWriter::new(BufWriter::new(f), 2).expect("CSV header")
        });
        let mut b = bag.then(|| BagRecorder::create(&bag_dir, &sc, spec.name()).expect("bag"));
        let mut acc = MetricsAcc::new(2, 2.0, sc.duration);
        let s = run_with(&sc, &spec, |r| {
            if let Some(w) = w.as_mut() {
                w.write(r).expect("CSV row");
            }
            if let Some(b) = b.as_mut() {
                b.add(r).expect("bag row");
            }
            if csv || bag {
                acc.add(r);
            }
        })
        .expect("scenario runs");
        if let Some(w) = w {
            w.finish().expect("CSV flush");
        }
        if let Some(b) = b {
            b.finish().expect("bag closed");
        }
        black_box((s.periods, acc.finish().task_rms));
        start.elapsed()
    };
    for (name, csv, bag) in [
        ("bare", false, false),
        ("csv", true, false),
        ("bag", false, true),
        ("csv_and_bag", true, true),
    ] {
        g.bench_function(name, |b| {
            b.iter_custom(|iters| (0..iters).map(|_| run(csv, bag)).sum())
        });
    }
    g.bench_function("csv_std_fmt", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| run_std_fmt()).sum())
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, output);
criterion_main!(benches);
