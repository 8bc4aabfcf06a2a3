//! File formats seamap reads and writes. Each file is one format; none of them knows the
//! network.

pub mod kfc;
