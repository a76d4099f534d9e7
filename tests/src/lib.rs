//! Shared test helpers and reference implementations.
