//! Writing an output directory all at once: everything goes to a temporary directory beside the
//! destination, renamed into place at the end, so a failed or refused run leaves nothing
//! half-written (and a previous result stays as it was).

use super::ExperimentError;
use std::path::{Path, PathBuf};

/// Marks a directory as an octoftc experiment output (which a later run may replace).
pub const MARKER: &str = ".octoftc-experiment";

/// A temporary output directory, removed unless committed.
#[derive(Debug)]
pub struct Staging {
    tmp: PathBuf,
    dest: PathBuf,
    committed: bool,
}

fn out_err(what: String) -> ExperimentError {
    ExperimentError::Output(what)
}

/// Whether `dest` may be replaced: absent, an empty directory, or an earlier output.
pub fn check_replaceable(dest: &Path) -> Result<(), ExperimentError> {
    match std::fs::symlink_metadata(dest) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(out_err(format!(
            "cannot use output directory {}: {e}",
            dest.display()
        ))),
        Ok(m) if !m.is_dir() => Err(out_err(format!(
            "output directory {} exists and is not a directory",
            dest.display()
        ))),
        Ok(_) => {
            let empty = std::fs::read_dir(dest)
                .map_err(|e| {
                    out_err(format!(
                        "cannot read output directory {}: {e}",
                        dest.display()
                    ))
                })?
                .next()
                .is_none();
            if empty || dest.join(MARKER).is_file() {
                Ok(())
            } else {
                Err(out_err(format!(
                    "output directory {} exists and is not an octoftc experiment output (no {MARKER} in it): refusing to replace it; choose another --out",
                    dest.display()
                )))
            }
        }
    }
}

impl Staging {
    /// Creates `.<name>.partial-<pid>` beside `dest` (and `dest`'s parent if needed).
    pub fn new(dest: &Path) -> Result<Self, ExperimentError> {
        check_replaceable(dest)?;
        let name = dest
            .file_name()
            .ok_or_else(|| out_err(format!("output directory {} has no name", dest.display())))?
            .to_string_lossy()
            .into_owned();
        let parent = match dest.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(|e| {
            out_err(format!(
                "cannot create {} for the output directory {}: {e}",
                parent.display(),
                dest.display()
            ))
        })?;
        let tmp = parent.join(format!(".{name}.partial-{}", std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)
                .map_err(|e| out_err(format!("cannot clear {}: {e}", tmp.display())))?;
        }
        std::fs::create_dir(&tmp).map_err(|e| {
            out_err(format!(
                "cannot write to {} (for the output directory {}): {e}",
                parent.display(),
                dest.display()
            ))
        })?;
        let s = Self {
            tmp,
            dest: dest.to_path_buf(),
            committed: false,
        };
        s.write(MARKER, "written by octoftc experiment\n")?;
        Ok(s)
    }

    pub fn path(&self) -> &Path {
        &self.tmp
    }

    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Creates a subdirectory.
    pub fn subdir(&self, name: &str) -> Result<PathBuf, ExperimentError> {
        let p = self.tmp.join(name);
        std::fs::create_dir_all(&p)
            .map_err(|e| out_err(format!("cannot create {}: {e}", p.display())))?;
        Ok(p)
    }

    /// Writes a file into the staging directory.
    pub fn write(&self, name: &str, contents: &str) -> Result<(), ExperimentError> {
        let p = self.tmp.join(name);
        std::fs::write(&p, contents)
            .map_err(|e| out_err(format!("cannot write {}: {e}", p.display())))
    }

    /// Moves the finished directory into place, replacing an earlier output.
    pub fn commit(mut self) -> Result<PathBuf, ExperimentError> {
        check_replaceable(&self.dest)?;
        let old = self.tmp.with_file_name(
            self.tmp
                .file_name()
                .map(|n| n.to_string_lossy().replace(".partial-", ".old-"))
                .unwrap_or_default(),
        );
        let had_old = self.dest.exists();
        if had_old {
            std::fs::rename(&self.dest, &old).map_err(|e| {
                out_err(format!(
                    "cannot move the earlier {} aside: {e}",
                    self.dest.display()
                ))
            })?;
        }
        if let Err(e) = std::fs::rename(&self.tmp, &self.dest) {
            if had_old {
                let _ = std::fs::rename(&old, &self.dest);
            }
            return Err(out_err(format!(
                "cannot move the results into {}: {e}",
                self.dest.display()
            )));
        }
        self.committed = true;
        if had_old {
            let _ = std::fs::remove_dir_all(&old);
        }
        Ok(self.dest.clone())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}
