use std::path::PathBuf;

use thiserror::Error;

/// A body model file that cannot be used, or a request it cannot serve. Every file error names
/// the file and the array (npz key) at fault.
#[derive(Debug, Error)]
pub enum BodyError {
    #[error("{}: cannot read", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    #[error("{}: not a readable .npz archive: {reason}", path.display())]
    NotNpz { path: PathBuf, reason: String },

    #[error("{}: missing the array \"{key}\" (a body model needs the SMPL layout: v_template, shapedirs, J_regressor, weights, kintree_table, f)", path.display())]
    MissingKey { path: PathBuf, key: &'static str },

    #[error("{}: \"{key}\": {reason}", path.display())]
    BadArray { path: PathBuf, key: &'static str, reason: String },

    #[error("{}: \"{key}\" has shape {found:?}, expected {expected}", path.display())]
    Shape { path: PathBuf, key: &'static str, found: Vec<usize>, expected: String },

    #[error("{}: \"{key}\" holds a non-finite value at flat index {index}", path.display())]
    NonFinite { path: PathBuf, key: &'static str, index: usize },

    #[error("{}: \"kintree_table\": {reason}", path.display())]
    Tree { path: PathBuf, reason: String },

    #[error("{what}")]
    Unsupported { what: String },

    #[error("{}: cannot write", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
