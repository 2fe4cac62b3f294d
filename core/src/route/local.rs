//! Heading-up local route images (being written).
