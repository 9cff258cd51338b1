//! Whole-or-nothing writes: a failed write leaves the old file, long names fit.

mod common;

use std::io::{self, Write};

use ac_train::store::{write_atomically, write_atomically_with};
use common::{names_in, ENOSPC};

#[test]
fn a_failed_write_leaves_the_old_file_and_no_temporary() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.json");
    write_atomically(&path, b"old").unwrap();
    let e = write_atomically_with(&path, |f| {
        f.write_all(b"half of the n")?;
        Err(io::Error::from_raw_os_error(ENOSPC))
    })
    .unwrap_err();
    assert_eq!(e.raw_os_error(), Some(ENOSPC));
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    assert_eq!(names_in(dir.path()), ["p.json"]);
}

#[test]
fn long_names_and_files_in_the_way_of_folders() {
    let dir = tempfile::tempdir().unwrap();
    for len in [200, 245, 250, 255] {
        let path = dir.path().join("n".repeat(len));
        write_atomically(&path, b"x").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"x", "{len}");
    }
    assert_eq!(names_in(dir.path()).len(), 4, "no temporary left");
    std::fs::write(dir.path().join("file"), "").unwrap();
    let e = write_atomically(&dir.path().join("file/sub/p.json"), b"x").unwrap_err();
    assert!(e.to_string().ends_with("file is a file"), "{e}");
}
