//! Whether an output path can be written, asked before the work that fills it.

/// Whether `path` can be written (a run's report, a map file), asked before
/// the work so that minutes of it do not end with nowhere to put the result:
/// its directory is made, and the file opened for appending (an existing
/// one is not touched; one made for the test is removed).
pub fn check_writable_file(path: &std::path::Path) -> Result<(), String> {
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| {
            format!(
                "{}: cannot make its directory {}: {e}",
                path.display(),
                dir.display()
            )
        })?;
    }
    let existed = path.exists();
    std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if !existed {
        let _ = std::fs::remove_file(path);
    }
    Ok(())
}

/// Whether files can be written into directory `dir` (made if missing), as
/// [`check_writable_file`] for the figures.
pub fn check_writable_dir(dir: &std::path::Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let probe = dir.join(format!(".write-test-{}", std::process::id()));
    check_writable_file(&probe)
        .map_err(|_| format!("{}: cannot write files into it", dir.display()))
}
