//! `farc_bag`: rosbag2 bags of FARC runs (live over DDS, or `farc_offline run --bag`).
//!
//! - `farc_bag info BAG`: storage, topics, types, hashes, QoS and counts.
//! - `farc_bag analyze BAG [BAG ...] --out DIR`: per bag the tracking metrics per
//!   ground/space phase, peak torques, the switch time, message rates and gaps (Markdown on
//!   stdout, JSON with `--json`), and the figures: per bag the tracking figure of each phase
//!   (the layout of the paper's Figs. 3–6), the controller's adaptive state and live
//!   prediction error over time when its `/diagnostics` carry them (`*_adaptive.png`), and
//!   one error figure of all bags (Fig. 7).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use farc_tools::analysis::{Options, analyse};
use farc_tools::plots;
use plant_sim::ArmParams;
use rosbag2::Bag;

#[derive(Parser)]
#[command(
    name = "farc_bag",
    version,
    about = "Metrics and figures from rosbag2 bags of FARC runs"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// What a bag holds: storage, topics, types, type hashes, QoS, counts.
    Info {
        /// Bag directory, or a .mcap / .db3 file.
        bag: PathBuf,
    },
    /// Tracking metrics, rates and gaps, and the paper's figures.
    Analyze {
        /// Bag directories (or .mcap / .db3 files); several are compared in one error figure.
        #[arg(required = true)]
        bags: Vec<PathBuf>,
        /// Label of each bag in tables and figures (default: the bag's name).
        #[arg(long)]
        label: Vec<String>,
        /// Output folder for the PNG figures (none written without it).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also write the metrics of every bag as JSON here.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Seconds at the start of each phase left out of its settled metrics.
        #[arg(long, default_value_t = 2.0)]
        skip: f64,
        /// The controller's reference topic, if remapped [default: /farc_controller/reference].
        #[arg(long)]
        reference_topic: Option<String>,
        /// The controller's tracking-error topic, if remapped
        /// [default: /farc_controller/tracking_error].
        #[arg(long)]
        error_topic: Option<String>,
        /// Plant node (its gravity_mode parameter events mark the phases).
        #[arg(long, default_value = "/plant_sim")]
        plant: String,
        /// Joint names in table order (default: as in the messages).
        #[arg(long, value_delimiter = ',')]
        joints: Vec<String>,
        /// Arm parameters (TOML, format of plant_sim/config/paper_arm.toml) for the forward
        /// kinematics. Default: the paper's Table 1 arm.
        #[arg(long)]
        arm: Option<PathBuf>,
    },
}

fn info(path: &PathBuf) -> Result<()> {
    let bag = Bag::open(path)?;
    println!(
        "bag: {} ({})",
        bag.path().display(),
        bag.storage().identifier()
    );
    if let Some(m) = bag.metadata() {
        println!(
            "metadata.yaml: version {}, {} messages, {:.3} s, written by {}",
            m.version,
            m.message_count,
            m.duration_ns as f64 * 1e-9,
            m.ros_distro
        );
        for (k, v) in &m.custom_data {
            println!("  {k}: {v}");
        }
    } else {
        println!("no metadata.yaml: topics read from the storage file");
    }
    println!("| topic | type | messages | type hash | offered QoS |");
    println!("|---|---|---|---|---|");
    for t in bag.topics() {
        let qos: Vec<String> = t
            .offered_qos
            .iter()
            .map(|q| {
                format!(
                    "{} {} {} {}",
                    q.reliability, q.durability, q.history, q.depth
                )
            })
            .collect();
        println!(
            "| {} | {} | {} | {} | {} |",
            t.name,
            t.type_name,
            t.message_count,
            if t.type_hash.is_empty() {
                "—"
            } else {
                &t.type_hash
            },
            if qos.is_empty() {
                "—".into()
            } else {
                qos.join("; ")
            }
        );
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn analyze(
    bags: &[PathBuf],
    labels: &[String],
    out: Option<&PathBuf>,
    json: Option<&PathBuf>,
    opts: &Options,
) -> Result<()> {
    if !labels.is_empty() && labels.len() != bags.len() {
        bail!(
            "{} --label for {} bags: give one per bag or none",
            labels.len(),
            bags.len()
        );
    }
    let mut reports = Vec::new();
    for (k, path) in bags.iter().enumerate() {
        let report = analyse(path, opts)?;
        let label = labels.get(k).cloned().unwrap_or_else(|| {
            path.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| format!("bag{k}"))
        });
        println!("{}", report.markdown());
        reports.push((label, report));
    }
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for (label, r) in &reports {
            let slug: String = label
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() {
                        c.to_ascii_lowercase()
                    } else {
                        '_'
                    }
                })
                .collect();
            for (k, p) in r.phases.iter().enumerate() {
                let png = dir.join(format!("{slug}_{}_{k}.png", p.mode));
                let title = format!("{label} — {} [{:.1}, {:.1}) s", p.mode, p.from_s, p.to_s);
                plots::tracking_figure(&png, &title, r.phase_rows(k))?;
                eprintln!("wrote {}", png.display());
            }
            if r.adaptive
                .iter()
                .any(|a| a.fields().iter().any(|f| f.1.is_some()))
            {
                let png = dir.join(format!("{slug}_adaptive.png"));
                plots::adaptive_figure(
                    &png,
                    &format!("{label} — adaptive state and prediction error"),
                    &[(label.as_str(), &r.adaptive)],
                )?;
                eprintln!("wrote {}", png.display());
            }
            if r.rows.iter().any(|row| row.base != [0.0; 3]) {
                let png = dir.join(format!("{slug}_base.png"));
                plots::base_figure(
                    &png,
                    &format!("{label} — base in orbit"),
                    &[(label.as_str(), &r.rows)],
                )?;
                eprintln!("wrote {}", png.display());
            }
        }
        let runs: Vec<(&str, &[closed_loop::Row])> = reports
            .iter()
            .map(|(l, r)| (l.as_str(), r.rows.as_slice()))
            .collect();
        let png = dir.join("errors.png");
        // The first bag's switches (each bag's times are from its own start).
        let marks: Vec<(f64, String)> = reports
            .first()
            .map(|(_, r)| {
                r.switches
                    .iter()
                    .map(|(t, mode)| (*t, format!("switch to {mode}")))
                    .collect()
            })
            .unwrap_or_default();
        plots::error_figure(&png, "Tracking errors (Fig. 7 layout)", &runs, &marks)?;
        eprintln!("wrote {}", png.display());
    }
    if let Some(path) = json {
        let list: Vec<serde_json::Value> = reports
            .iter()
            .map(|(l, r)| {
                let mut v = serde_json::to_value(r).expect("a report serializes");
                v["label"] = serde_json::Value::String(l.clone());
                v
            })
            .collect();
        std::fs::write(path, serde_json::to_string_pretty(&list)?)
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Info { bag } => info(&bag),
        Command::Analyze {
            bags,
            label,
            out,
            json,
            skip,
            reference_topic,
            error_topic,
            plant,
            joints,
            arm,
        } => {
            let arm = match arm {
                Some(p) => {
                    let text = std::fs::read_to_string(&p)
                        .with_context(|| format!("reading {}", p.display()))?;
                    ArmParams::from_toml_str(&text)
                        .with_context(|| format!("in {}", p.display()))?
                }
                None => ArmParams::paper(),
            };
            if !(skip.is_finite() && skip >= 0.0) {
                bail!("--skip must be a finite number of seconds >= 0, got {skip}");
            }
            let defaults = Options::default();
            let opts = Options {
                reference_topic: reference_topic.unwrap_or(defaults.reference_topic),
                error_topic: error_topic.unwrap_or(defaults.error_topic),
                plant,
                joints,
                arm,
                skip_s: skip,
            };
            analyze(&bags, &label, out.as_ref(), json.as_ref(), &opts)
        }
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("farc_bag: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
