//! gersho
