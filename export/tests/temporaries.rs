//! What a signal handler's exit leaves: registered temporaries removed, a directory set aside by a replacement moved back. One test in its own binary, since `abandon` keeps the registry locked for the rest of the process.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs;

use gpo_export::temporaries::{abandon, create, registered, set_aside};

#[test]
fn abandon_removes_temporaries_and_restores_what_was_set_aside() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    // A finished write unregisters its temporary.
    {
        let (_, _token) =
            create(|| fs::write(d.join("done.tmp"), b"x").map(|()| ((), d.join("done.tmp"))))
                .unwrap();
        fs::rename(d.join("done.tmp"), d.join("done")).unwrap();
    }
    assert_eq!(registered(), 0);
    // Mid-write: a temporary file, a staged directory, and the directory it
    // replaces already moved aside.
    let (_, _file) =
        create(|| fs::write(d.join(".f.tmp-1"), b"half").map(|()| ((), d.join(".f.tmp-1"))))
            .unwrap();
    let (_, _dir) =
        create(|| fs::create_dir(d.join(".out.tmp-1")).map(|()| ((), d.join(".out.tmp-1"))))
            .unwrap();
    fs::write(d.join(".out.tmp-1/a"), b"new").unwrap();
    fs::create_dir(d.join("out")).unwrap();
    fs::write(d.join("out/a"), b"old").unwrap();
    let _aside = set_aside(&d.join(".out.old-1"), &d.join("out"));
    fs::rename(d.join("out"), d.join(".out.old-1")).unwrap();
    assert_eq!(registered(), 3);

    assert_eq!(abandon(), 3);
    let mut left: Vec<String> = fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["done", "out"]);
    assert_eq!(fs::read(d.join("out/a")).unwrap(), b"old");
}
