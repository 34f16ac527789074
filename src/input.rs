//! Reading the files a command takes as input. Only regular files are read: a FIFO blocks until
//! someone writes to it and a device such as `/dev/zero` never ends, so `--scene /dev/zero`
//! hung `render` until it was killed. The error reads as the OS's would, so callers keep their
//! messages ("cannot read: ...").

use std::io;
use std::path::Path;

fn regular(path: &Path) -> io::Result<()> {
    let meta = std::fs::metadata(path)?;
    if meta.is_file() {
        return Ok(());
    }
    let what = if meta.is_dir() {
        "is a directory"
    } else {
        "is not a regular file (a pipe, socket or device)"
    };
    Err(io::Error::new(io::ErrorKind::InvalidInput, what))
}

/// A regular file opened for reading (to map it, `field::io`).
pub fn open(path: impl AsRef<Path>) -> io::Result<std::fs::File> {
    let path = path.as_ref();
    regular(path)?;
    std::fs::File::open(path)
}

/// `std::fs::read` of a regular file.
pub fn read(path: impl AsRef<Path>) -> io::Result<Vec<u8>> {
    let path = path.as_ref();
    regular(path)?;
    std::fs::read(path)
}

/// `std::fs::read_to_string` of a regular file.
pub fn read_to_string(path: impl AsRef<Path>) -> io::Result<String> {
    let path = path.as_ref();
    regular(path)?;
    std::fs::read_to_string(path)
}

/// A JSON input that cannot be used, as `parse_json` and `read_json` report it; the callers
/// add the file's path.
#[derive(Debug, thiserror::Error)]
pub enum JsonError {
    #[error("cannot read: {0}")]
    Read(#[from] io::Error),
    /// `field` is the path to where it went wrong (`components[2].node`), absent at the top.
    #[error("{}{message}", field.as_ref().map_or(String::new(), |f| format!("{f}: ")))]
    Parse {
        field: Option<String>,
        message: String,
    },
}

/// `text` as JSON of a `T`, with an error that names the field where it went wrong
/// (`components[2].node: invalid type: string "x", expected usize at line 9 column 20`), not
/// only the line and column.
pub fn parse_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, JsonError> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        JsonError::Parse {
            field: (path != ".").then_some(path),
            message: e.into_inner().to_string(),
        }
    })?;
    de.end().map_err(|e| JsonError::Parse {
        field: None,
        message: e.to_string(),
    })?;
    Ok(value)
}

/// The JSON file at `path` as a `T`: "cannot read: ..." or `parse_json`'s message naming the
/// field (the callers add the path).
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, JsonError> {
    parse_json(&read_to_string(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_regular_files_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a.json");
        std::fs::write(&file, "{}").unwrap();
        assert_eq!(read_to_string(&file).unwrap(), "{}");
        assert_eq!(read(&file).unwrap(), b"{}");
        let err = read(dir.path()).unwrap_err();
        assert!(err.to_string().contains("directory"), "{err}");
        // a device that never ends: refused before reading a byte
        let err = read("/dev/zero").unwrap_err();
        assert!(err.to_string().contains("not a regular file"), "{err}");
        assert!(read(dir.path().join("missing")).is_err());
    }

    #[derive(Debug, serde::Deserialize)]
    struct Plan {
        #[allow(dead_code)]
        components: Vec<Component>,
    }

    #[derive(Debug, serde::Deserialize)]
    struct Component {
        #[allow(dead_code)]
        node: usize,
    }

    #[test]
    fn json_errors_name_the_field() {
        let err = parse_json::<Plan>(r#"{"components": [{"node": 1}, {"node": "x"}]}"#);
        let err = err.unwrap_err();
        assert!(
            matches!(&err, JsonError::Parse { field: Some(f), .. } if f == "components[1].node"),
            "{err:?}"
        );
        assert!(
            err.to_string()
                .starts_with("components[1].node: invalid type")
        );
        let err = parse_json::<Plan>(r#"{"components": [{}]}"#)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("components[0]") && err.contains("missing field `node`"),
            "{err}"
        );
        let err = parse_json::<Plan>(r#"{"components": []} x"#).unwrap_err();
        assert!(matches!(&err, JsonError::Parse { field: None, .. }));
        assert!(err.to_string().contains("trailing characters"), "{err}");
        assert_eq!(
            parse_json::<Plan>(r#"{"components": []}"#)
                .unwrap()
                .components
                .len(),
            0
        );
    }
}
