//! Intention labels from demonstration (being written).
