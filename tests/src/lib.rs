//! Helpers of the node tests over DDS: start the node binaries as processes on a test's own
//! `ROS_DOMAIN_ID`, stop them with SIGINT, and make a ros2-client participant on the same
//! domain. Run the tests inside `tests/netns.sh` so that DDS traffic stays on loopback.
//!
//! The binaries are taken from `FARC_BIN_DIR` (default `<workspace>/target/release`):
//! build them first (`cargo build --release -p plant_sim -p farc_controller`).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::time::{Duration, Instant};

/// A domain id of this test's own: 120..=219, offset by the process id so that parallel
/// test binaries rarely collide (the rclpy tests use 1..=101).
pub fn domain_id() -> u16 {
    static NEXT: AtomicU16 = AtomicU16::new(0);
    let k = NEXT.fetch_add(1, Ordering::SeqCst);
    120 + ((std::process::id() as u16).wrapping_mul(7).wrapping_add(k)) % 100
}

/// Where the node binaries are.
pub fn bin_dir() -> PathBuf {
    std::env::var_os("FARC_BIN_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/release"))
}

/// A node process, stopped with SIGINT (then SIGKILL) when dropped.
pub struct NodeProcess {
    pub name: String,
    child: Child,
    log: PathBuf,
}

impl NodeProcess {
    /// Start `binary` with `--ros-args` `args` on `domain`; output goes to a log file.
    pub fn start(binary: &str, domain: u16, args: &[&str]) -> NodeProcess {
        let path = bin_dir().join(binary);
        assert!(
            path.exists(),
            "{} not found: build the nodes first (cargo build --release -p plant_sim -p farc_controller)",
            path.display()
        );
        let log =
            std::env::temp_dir().join(format!("{binary}_{domain}_{}.log", std::process::id()));
        let out = std::fs::File::create(&log).expect("log file");
        let child = Command::new(&path)
            .arg("--ros-args")
            .args(args)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .stdout(out.try_clone().expect("log file"))
            .stderr(out)
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", path.display()));
        NodeProcess {
            name: binary.to_string(),
            child,
            log,
        }
    }

    /// SIGINT, then wait up to `timeout`; returns the exit code (None if it had to be killed).
    pub fn stop(&mut self, timeout: Duration) -> Option<i32> {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as i32, libc::SIGINT);
        }
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Ok(Some(status)) = self.child.try_wait() {
                return status.code();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        None
    }

    /// The node's process id (for /proc readings).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The node's output so far (for assertion messages).
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for NodeProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.stop(Duration::from_secs(3));
        }
    }
}

/// A ros2-client context on `domain` (the test side of the conversation).
pub fn context(domain: u16) -> ros2_client::Context {
    ros2_client::Context::with_options(ros2_client::ContextOptions::new().domain_id(domain))
        .expect("DDS context")
}
