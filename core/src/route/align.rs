//! DTW alignment of a drive to its global route (being written).
