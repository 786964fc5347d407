//! Association (being written).
