//! The offline run's CSV output: deterministic to the bit, with the columns the figures and
//! users read.

use closed_loop::cases::Named;
use closed_loop::runner::{Noise, Scenario, Schedule, run_with};
use farc_tools::csv::{CsvWriter, header};

/// Claim: the run is deterministic — the same inputs (noise seed included) give a
/// bit-identical CSV, and another seed gives a different one.
#[test]
fn runs_are_bit_identical() {
    let csv = |seed: u64| {
        let mut sc = Scenario::paper(Schedule::GroundThenSpace { switch_at: 1.0 });
        sc.duration = 2.0;
        sc.noise = Some(Noise {
            q_std: 1e-4,
            qd_std: 1e-3,
            seed,
        });
        let mut w = CsvWriter::new(Vec::new(), 2).unwrap();
        run_with(&sc, &Named::Farc.spec(None), |r| w.write(r).unwrap()).unwrap();
        w.finish().unwrap()
    };
    let (a, b, c) = (csv(7), csv(7), csv(8));
    assert_eq!(a, b);
    assert_ne!(a, c);
    let text = String::from_utf8(a).unwrap();
    let first = text.lines().next().unwrap();
    assert_eq!(first, header(2).join(","));
    for col in [
        "t",
        "q_1",
        "qd_2",
        "q_ref_1",
        "qd_ref_2",
        "tau_1",
        "ee_x",
        "ee_ref_y",
        "base_theta",
        "mode",
    ] {
        assert!(first.split(',').any(|c| c == col), "{col} in header");
    }
    assert_eq!(text.lines().count(), 2001);
}
