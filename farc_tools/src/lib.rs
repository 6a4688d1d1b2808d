//! What is made of the closed loop's runs (`closed_loop`) and of the nodes' bags: rosbag2
//! bags of offline runs written as the nodes publish them ([`bag`]), the analysis of any
//! such bag into the paper's metrics ([`analysis`]), CSV time series ([`csv`]), figures
//! ([`plots`]), the measured reproduction study ([`study`], `docs/results.md`) and the
//! learning variant's report ([`learning_report`], `docs/learning.md`). The command-line
//! tools `farc_offline` (runs, the paper's figures, studies, soaks) and `farc_bag` (bag
//! analysis) are this crate's binaries.

pub mod analysis;
pub mod bag;
pub mod csv;
pub mod learning_report;
pub mod plots;
pub mod study;
