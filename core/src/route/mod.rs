//! The planned route as the network sees it: DTW alignment of the drive to the global route
//! (`align`), heading-up local route images with localization offsets (`local`), and fake
//! routes at junctions (`fake`).

pub mod align;
pub mod fake;
pub mod local;
