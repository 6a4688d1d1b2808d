//! The process's memory, for `/diagnostics`: resident set size (`/proc/self/statm`) and, with
//! glibc, the heap as the allocator itself counts it (`mallinfo2`: bytes handed out and not
//! yet freed, over all arenas and mmapped blocks). RSS alone cannot tell a leak from pages
//! faulted in once or from fragmentation; bytes in use can: a leak is in-use bytes that keep
//! growing.
//!
//! Call it off the real-time path: `mallinfo2` locks each malloc arena while it walks it.

use msgs::KeyValue;

/// A snapshot of the process's memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MemoryUse {
    /// Resident set size \[KiB\]; `None` without `/proc`.
    pub rss_kib: Option<u64>,
    /// Heap bytes in use (allocated, not freed), incl. mmapped blocks; `None` without glibc.
    pub heap_in_use_bytes: Option<u64>,
    /// Heap bytes obtained from the system (arenas + mmapped blocks); `None` without glibc.
    pub heap_total_bytes: Option<u64>,
}

impl MemoryUse {
    /// The process's memory now.
    pub fn now() -> MemoryUse {
        let (heap_in_use_bytes, heap_total_bytes) = heap();
        MemoryUse {
            rss_kib: rss_kib(),
            heap_in_use_bytes,
            heap_total_bytes,
        }
    }

    /// Diagnostics keys `rss_kib`, `heap_in_use_kib`, `heap_total_kib` (`n/a` where unknown).
    pub fn keys(&self) -> [KeyValue; 3] {
        let kib = |v: Option<u64>, div: u64| v.map_or("n/a".to_string(), |b| (b / div).to_string());
        [
            KeyValue::new("rss_kib", kib(self.rss_kib, 1)),
            KeyValue::new("heap_in_use_kib", kib(self.heap_in_use_bytes, 1024)),
            KeyValue::new("heap_total_kib", kib(self.heap_total_bytes, 1024)),
        ]
    }
}

fn rss_kib() -> Option<u64> {
    // statm: size resident shared text lib data dt, in pages.
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * page_kib())
}

fn page_kib() -> u64 {
    #[cfg(unix)]
    {
        // SAFETY: sysconf has no preconditions.
        let p = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
        if p > 0 {
            return p as u64 / 1024;
        }
    }
    4
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn heap() -> (Option<u64>, Option<u64>) {
    // SAFETY: mallinfo2 has no preconditions (glibc >= 2.33).
    let mi = unsafe { libc::mallinfo2() };
    (
        Some((mi.uordblks + mi.hblkhd) as u64),
        Some((mi.arena + mi.hblkhd) as u64),
    )
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn heap() -> (Option<u64>, Option<u64>) {
    (None, None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[test]
    fn heap_in_use_follows_allocations_and_frees() {
        let before = MemoryUse::now();
        let rss = before.rss_kib.unwrap();
        assert!(rss > 100, "{before:?}");
        let in_use = before.heap_in_use_bytes.unwrap();
        // 8 MiB held (touched, so it is resident too), then freed.
        let block = vec![1u8; 8 << 20];
        let during = MemoryUse::now();
        assert!(
            during.heap_in_use_bytes.unwrap() >= in_use + (8 << 20),
            "{before:?} -> {during:?}"
        );
        assert!(during.heap_total_bytes.unwrap() >= during.heap_in_use_bytes.unwrap());
        assert!(
            during.rss_kib.unwrap() >= rss + 7 * 1024,
            "{before:?} -> {during:?}"
        );
        drop(std::hint::black_box(block));
        let after = MemoryUse::now();
        assert!(
            after.heap_in_use_bytes.unwrap() < in_use + (1 << 20),
            "freed: {during:?} -> {after:?}"
        );
    }

    #[test]
    fn keys_in_kib_or_na() {
        let m = MemoryUse {
            rss_kib: Some(14_728),
            heap_in_use_bytes: Some(3 * 1024 * 1024 + 5),
            heap_total_bytes: None,
        };
        let k = m.keys();
        let kv: Vec<(&str, &str)> = k
            .iter()
            .map(|k| (k.key.as_str(), k.value.as_str()))
            .collect();
        assert_eq!(
            kv,
            [
                ("rss_kib", "14728"),
                ("heap_in_use_kib", "3072"),
                ("heap_total_kib", "n/a")
            ]
        );
    }
}
