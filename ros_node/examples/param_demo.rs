//! A node serving declared parameters (`ros_conventions::params`) with [`ros_node::params`], for trying `ros2 param` /
//! rclpy against it (`tests/python/test_param_server.py` drives it).
//!
//! ```sh
//! ROS_DOMAIN_ID=7 cargo run -p ros_node --example param_demo -- [node_name] [-p name:=value]...
//! ```
//!
//! Parameters:
//!
//! | name | type | default | constraint | run time |
//! |---|---|---|---|---|
//! | `gravity_mode` | string | `ground` | one of `ground`, `space` (validator) | writable |
//! | `gain` | double | `10.0` | `[0, 1000]` | writable |
//! | `rate_hz` | integer | `100` | `[1, 1000]` | read-only |
//! | `joints` | string array | `[joint1, joint2]` | — | read-only |
//! | `enabled` | bool | `true` | — | writable |
//!
//! `-p name:=value` overrides a start-up value (value syntax: `true`/`false`, an integer,
//! a number with `.` or exponent, `[a, b]` for a string array, anything else a string).
//! An invalid override makes the node exit with status 1 and the reason on stderr.
//!
//! Stdout: `READY <node>` once serving, then `CHANGED name=value` per accepted change.
//! SIGINT / SIGTERM / SIGHUP stop it with status 0.

use std::error::Error;
use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

use ros_conventions::params::{DisplayValue, ParamDecl, Validator, Value as ParameterValue};
use ros_node::params::ParameterServer;
use ros2_client::{Context, ContextOptions, NodeName, NodeOptions};

const GRAVITY_MODES: [&str; 2] = ["ground", "space"];

fn declarations() -> Vec<ParamDecl> {
    vec![
        ParamDecl::new(
            "gravity_mode",
            ParameterValue::String("ground".into()),
            "Gravity model of the plant: ground (9.81 m/s² along -z) or space (none)",
        )
        .constraints("one of: ground, space"),
        ParamDecl::new(
            "gain",
            ParameterValue::Double(10.0),
            "Proportional gain, N·m/rad",
        )
        .float_range(0.0, 1000.0, 0.0),
        ParamDecl::new(
            "rate_hz",
            ParameterValue::Integer(100),
            "Control loop rate, Hz",
        )
        .integer_range(1, 1000, 0)
        .read_only(),
        ParamDecl::new(
            "joints",
            ParameterValue::StringArray(vec!["joint1".into(), "joint2".into()]),
            "Joint names, base to tip",
        )
        .read_only(),
        ParamDecl::new(
            "enabled",
            ParameterValue::Boolean(true),
            "Output torques (false: hold zero torque)",
        ),
    ]
}

fn validator() -> Validator {
    Box::new(|_store, params| {
        for (name, value) in params {
            if name == "gravity_mode"
                && !matches!(value, ParameterValue::String(s) if GRAVITY_MODES.contains(&s.as_str()))
            {
                return Err(format!(
                    "gravity_mode must be one of: {} (got '{}')",
                    GRAVITY_MODES.join(", "),
                    DisplayValue(value)
                ));
            }
        }
        Ok(())
    })
}

/// `true`/`false`, integer, float, `[a, b]` (strings), else string.
fn parse_value(text: &str) -> ParameterValue {
    let t = text.trim();
    match t {
        "true" => return ParameterValue::Boolean(true),
        "false" => return ParameterValue::Boolean(false),
        _ => {}
    }
    if let Ok(i) = t.parse::<i64>() {
        return ParameterValue::Integer(i);
    }
    if let Ok(f) = t.parse::<f64>() {
        return ParameterValue::Double(f);
    }
    if let Some(inner) = t.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
        let items = inner
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .collect();
        return ParameterValue::StringArray(items);
    }
    ParameterValue::String(t.to_string())
}

struct Args {
    node_name: String,
    overrides: Vec<(String, ParameterValue)>,
}

fn parse_args(argv: impl Iterator<Item = String>) -> Result<Args, String> {
    let mut node_name = None;
    let mut overrides = vec![];
    let mut argv = argv;
    while let Some(arg) = argv.next() {
        match arg.as_str() {
            "--ros-args" => {}
            "-p" | "--param" => {
                let spec = argv
                    .next()
                    .ok_or_else(|| format!("{arg} needs name:=value"))?;
                let (name, value) = spec
                    .split_once(":=")
                    .ok_or_else(|| format!("{arg} {spec}: expected name:=value"))?;
                overrides.push((name.to_string(), parse_value(value)));
            }
            flag if flag.starts_with('-') => return Err(format!("unknown option {flag}")),
            name if node_name.is_none() => node_name = Some(name.to_string()),
            extra => return Err(format!("unexpected argument {extra}")),
        }
    }
    Ok(Args {
        node_name: node_name.unwrap_or_else(|| "param_demo".to_string()),
        overrides,
    })
}

fn domain_id() -> Result<u16, String> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(s) if !s.trim().is_empty() => s
            .trim()
            .parse()
            .map_err(|e| format!("ROS_DOMAIN_ID={s}: {e}")),
        _ => Ok(0),
    }
}

fn run() -> Result<(), Box<dyn Error>> {
    let args = parse_args(std::env::args().skip(1))?;
    let context = Context::with_options(ContextOptions::new().domain_id(domain_id()?))?;
    let mut node = context.new_node(
        NodeName::new("/", &args.node_name)?,
        NodeOptions::new()
            .enable_rosout(true)
            .start_parameter_services(false),
    )?;
    let (server, mut changes) =
        ParameterServer::new(&mut node, declarations(), args.overrides, validator())?;
    for (name, value) in server.store().values() {
        log::info!("start-up {name} = {}", DisplayValue(&value));
    }

    // SIGINT, SIGTERM, SIGHUP (ctrlc's `termination` feature). The handler runs on its own
    // thread; the runtime's epoll wait retries EINTR itself, so no call of ours sees it.
    let (stop_tx, mut stop_rx) = tokio::sync::mpsc::channel::<()>(1);
    ctrlc::set_handler(move || {
        let _ = stop_tx.try_send(());
    })?;

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let spinner = rt.spawn(node.spinner()?.spin());
    let serving = rt.spawn(server.serve());

    let mut out = std::io::stdout().lock();
    writeln!(out, "READY {}", node.fully_qualified_name())?;
    out.flush()?;
    rt.block_on(async {
        loop {
            tokio::select! {
                _ = stop_rx.recv() => break,
                batch = changes.recv() => match batch {
                    Some(batch) => {
                        for (name, value) in batch {
                            writeln!(out, "CHANGED {name}={}", DisplayValue(&value))?;
                        }
                        out.flush()?;
                    }
                    None => break, // the server is gone
                },
            }
        }
        Ok::<(), std::io::Error>(())
    })?;

    // Stop serving (drops the servers), then drop the node, which stops its spinner, then
    // wait for the spinner: stopping the spinner first logs "Cannot notify spin task".
    serving.abort();
    let _ = rt.block_on(serving);
    drop(node);
    match rt.block_on(async { tokio::time::timeout(Duration::from_secs(5), spinner).await }) {
        Ok(Ok(Ok(()))) => {}
        Ok(Ok(Err(e))) => log::warn!("spinner ended with {e:?}"),
        Ok(Err(e)) => log::warn!("spinner task failed: {e}"),
        Err(_) => log::warn!("spinner did not stop within 5 s"),
    }
    rt.shutdown_timeout(Duration::from_secs(1));
    Ok(())
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("param_demo: {e}");
            ExitCode::FAILURE
        }
    }
}
