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
}
