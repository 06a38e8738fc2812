//! End-to-end test helpers: the built node binaries, unique DDS domains, child processes that
//! are stopped with SIGTERM, a ros2-client peer in the test process, fixture model
//! directories, and the Python interpreter of the independent peers.

pub mod fixture;
pub mod peer;
pub mod process;

pub use fixture::{fixture_model, scratch_dir};
pub use peer::{recv, recv_until, Peer};
pub use process::{bin_path, python, unique_domain, Proc};
