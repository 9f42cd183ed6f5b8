//! Reading an input file (a scenario, a plan) without trusting it: only a
//! regular file is read, never more than a cap, and nothing can block.
//!
//! The file is opened with `O_NONBLOCK` (so that opening a FIFO with no
//! writer returns at once instead of waiting for one), then its type is
//! checked on the open descriptor (so that it cannot be swapped between the
//! check and the read): a FIFO, a socket, a device or a directory is
//! refused. Its size is checked before a byte is read, and the read itself
//! stops one byte past the cap.

use std::io::Read as _;
use std::path::Path;

/// Why an input file is not read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InputError {
    /// It could not be opened or read.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// It is not a regular file.
    #[error("not a regular file ({kind}): expected a {what} file")]
    NotRegular {
        /// What it is instead: `a FIFO`, `a directory`, ...
        kind: &'static str,
        /// What was expected: `scenario`, `plan`.
        what: &'static str,
    },
    /// It is larger than the cap.
    #[error("{size} bytes, larger than {limit} bytes")]
    TooLarge {
        /// Its size (or at least that many bytes), bytes.
        size: u64,
        /// The cap, bytes.
        limit: u64,
    },
}

/// What a file that is not regular is, in words.
fn kind_of(file_type: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt as _;
    if file_type.is_dir() {
        "a directory"
    } else if file_type.is_fifo() {
        "a FIFO"
    } else if file_type.is_socket() {
        "a socket"
    } else if file_type.is_char_device() {
        "a character device"
    } else if file_type.is_block_device() {
        "a block device"
    } else {
        "not a file"
    }
}

/// Reads the regular file at `path` as UTF-8 text of at most `limit`
/// bytes; `what` names the kind of file expected in errors.
///
/// # Errors
/// [`InputError`]: it cannot be opened or read, is not a regular file, or
/// is larger than `limit`.
pub fn read_capped(path: &Path, limit: u64, what: &'static str) -> Result<String, InputError> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(rustix::fs::OFlags::NONBLOCK.bits() as i32)
        .open(path)?;
    let meta = file.metadata()?;
    if !meta.file_type().is_file() {
        return Err(InputError::NotRegular {
            kind: kind_of(meta.file_type()),
            what,
        });
    }
    if meta.len() > limit {
        return Err(InputError::TooLarge {
            size: meta.len(),
            limit,
        });
    }
    let mut text = String::new();
    file.take(limit + 1).read_to_string(&mut text)?;
    if text.len() as u64 > limit {
        return Err(InputError::TooLarge {
            size: text.len() as u64,
            limit,
        });
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directories_and_devices_are_refused_regular_files_read() {
        let dir = std::env::temp_dir();
        let e = read_capped(&dir, 10, "plan").expect_err("a directory");
        assert_eq!(
            e.to_string(),
            "not a regular file (a directory): expected a plan file"
        );
        let e = read_capped(Path::new("/dev/zero"), 10, "plan").expect_err("a device");
        assert!(e.to_string().contains("a character device"), "{e}");
        let f = dir.join(format!("volley-input-{}.txt", std::process::id()));
        std::fs::write(&f, "hello").expect("write");
        assert_eq!(read_capped(&f, 5, "plan").expect("read"), "hello");
        let e = read_capped(&f, 4, "plan").expect_err("too large");
        assert_eq!(e.to_string(), "5 bytes, larger than 4 bytes");
        let _ = std::fs::remove_file(&f);
    }
}
