//! End-to-end test helpers (spawning nodes, domain ids, Python peers).
