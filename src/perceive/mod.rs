//! Perception (being written).
