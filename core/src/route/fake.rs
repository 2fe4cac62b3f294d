//! Fake routes at junctions (being written).
