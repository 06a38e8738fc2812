//! End-to-end test helpers: the built node binaries, unique DDS domains, child processes that
//! are stopped with SIGTERM, a ros2-client peer in the test process, fixture model
//! directories, the Python interpreter of the independent peers and the Python checks.

pub mod fixture;
pub mod peer;
pub mod process;
pub mod python_check;

pub use fixture::{fixture_model, scratch_dir};
pub use peer::{recv, recv_until, Peer};
pub use process::{bin_path, python, unique_domain, Proc};
pub use python_check::{check_rrd, run_python_check};
