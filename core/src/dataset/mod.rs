//! The balanced k-frame sequence dataset (being written).
