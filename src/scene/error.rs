//! Scene errors. Every error names the file; those about content also name the
//! prim path (`/` for stage-level fields) and the field, so a pipeline log says
//! exactly what to fix.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{}: cannot read: {source}", file.display())]
    Io {
        file: PathBuf,
        source: std::io::Error,
    },

    #[error("{}: malformed JSON at line {line}, column {column}: {message}", file.display())]
    Json {
        file: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },

    #[error("{}: {prim}: {field}: {message}", file.display())]
    Invalid {
        file: PathBuf,
        prim: String,
        field: String,
        message: String,
    },

    #[error("{}: USD export failed:\n{stderr}", file.display())]
    Export { file: PathBuf, stderr: String },
}

impl SceneError {
    pub fn invalid(
        file: &std::path::Path,
        prim: &str,
        field: &str,
        message: impl Into<String>,
    ) -> SceneError {
        SceneError::Invalid {
            file: file.to_path_buf(),
            prim: prim.to_string(),
            field: field.to_string(),
            message: message.into(),
        }
    }

    /// The field an `Invalid` error names (tests and tools match on it).
    pub fn field(&self) -> Option<&str> {
        match self {
            SceneError::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }

    pub fn prim(&self) -> Option<&str> {
        match self {
            SceneError::Invalid { prim, .. } => Some(prim),
            _ => None,
        }
    }
}
