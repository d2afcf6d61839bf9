//! Scenario files (todo).
