//! Outputs that appear only when a command succeeds.
//!
//! Every file or folder a command writes is first written beside its destination under a name
//! marked `partial` (`trace.log` → `trace.partial.log`, `joints` → `joints.partial`) and renamed into
//! place when the command has produced all of it. A command that fails removes its partial files and
//! leaves what existed untouched; a command that is killed leaves them, so an interrupted run is
//! marked as partial and never mistaken for a finished one (the next run replaces them).

use crate::fail::{Fail, Result};
use std::path::{Path, PathBuf};

/// The partial name of `dest`: `partial` before its extension (`a/trace.log` → `a/trace.partial.log`).
pub fn partial_path(dest: &Path) -> PathBuf {
    let stem = dest
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let name = match dest.extension() {
        Some(e) => format!("{stem}.partial.{}", e.to_string_lossy()),
        None => format!("{stem}.partial"),
    };
    dest.with_file_name(name)
}

fn remove_any(p: &Path) -> std::io::Result<()> {
    match std::fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => std::fs::remove_dir_all(p),
        Ok(_) => std::fs::remove_file(p),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

/// Refuse an output that would replace one of the command's inputs (or a folder holding one).
pub fn refuse_overwrite(output: &Path, inputs: &[PathBuf]) -> Result {
    let Ok(out) = output.canonicalize() else {
        return Ok(()); // does not exist yet: it cannot be an input
    };
    for i in inputs {
        if let Ok(i) = i.canonicalize()
            && (i == out || (out.is_dir() && i.parent() == Some(out.as_path())))
        {
            return Err(Fail::usage(format!(
                "output {} would overwrite the input {}; choose another output",
                output.display(),
                i.display()
            )));
        }
    }
    Ok(())
}

/// How a staged output reaches its destination.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    /// The partial file or folder replaces the destination.
    Replace,
    /// The partial folder's files move into the destination folder, replacing those of the same
    /// name and leaving the others.
    Merge,
}

/// The outputs of one command, staged until [`Outputs::commit`].
#[derive(Debug, Default)]
pub struct Outputs {
    /// (partial, destination, how).
    items: Vec<(PathBuf, PathBuf, Mode)>,
    committed: bool,
}

impl Outputs {
    /// No outputs yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Stage `dest`: returns the partial path to write it at (any stale partial of an interrupted run
    /// is removed, `dest`'s folder created). At commit, a staged output the command did not produce
    /// removes `dest`, so no output of an earlier run is left beside the new ones.
    pub fn stage(&mut self, dest: &Path) -> Result<PathBuf> {
        self.stage_as(dest, Mode::Replace)
    }

    /// Stage files into the folder `dest`: returns the partial folder to write them in; at commit
    /// they move into `dest`, replacing files of the same name and leaving the others.
    pub fn stage_files_in(&mut self, dest: &Path) -> Result<PathBuf> {
        let tmp = self.stage_as(dest, Mode::Merge)?;
        std::fs::create_dir_all(&tmp)
            .map_err(|e| format!("cannot create {}: {e}", tmp.display()))?;
        Ok(tmp)
    }

    fn stage_as(&mut self, dest: &Path, mode: Mode) -> Result<PathBuf> {
        let tmp = partial_path(dest);
        remove_any(&tmp).map_err(|e| format!("cannot remove {}: {e}", tmp.display()))?;
        if let Some(d) = dest.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d)
                .map_err(|e| format!("cannot create {}: {e}", d.display()))?;
        }
        self.items.push((tmp.clone(), dest.to_path_buf(), mode));
        Ok(tmp)
    }

    /// Stage a figure's `STEM.png` and `STEM.svg`; returns the partial stem to draw at.
    pub fn stage_figure(&mut self, stem: &Path) -> Result<PathBuf> {
        let png = self.stage(&crate::plot::with_ext(stem, "png"))?;
        self.stage(&crate::plot::with_ext(stem, "svg"))?;
        Ok(png.with_extension(""))
    }

    /// Move every staged output into place.
    pub fn commit(mut self) -> Result {
        self.committed = true;
        for (tmp, dest, mode) in &self.items {
            let gone = |e: std::io::Error| format!("cannot replace {}: {e}", dest.display());
            if *mode == Mode::Merge {
                merge(tmp, dest)?;
            } else if tmp.exists() {
                if dest.is_dir() {
                    remove_any(dest).map_err(gone)?;
                }
                std::fs::rename(tmp, dest).map_err(|e| {
                    format!("cannot move {} to {}: {e}", tmp.display(), dest.display())
                })?;
            } else {
                remove_any(dest).map_err(gone)?;
            }
        }
        Ok(())
    }
}

/// Move the files of folder `from` into folder `to` (replacing those of the same name), then remove `from`.
fn merge(from: &Path, to: &Path) -> Result {
    std::fs::create_dir_all(to).map_err(|e| format!("cannot create {}: {e}", to.display()))?;
    let entries = std::fs::read_dir(from).map_err(|e| format!("{}: {e}", from.display()))?;
    for e in entries {
        let e = e.map_err(|e| format!("{}: {e}", from.display()))?;
        let dest = to.join(e.file_name());
        if dest.is_dir() {
            remove_any(&dest).map_err(|err| format!("cannot replace {}: {err}", dest.display()))?;
        }
        std::fs::rename(e.path(), &dest).map_err(|err| {
            format!(
                "cannot move {} to {}: {err}",
                e.path().display(),
                dest.display()
            )
        })?;
    }
    remove_any(from).map_err(|e| format!("cannot remove {}: {e}", from.display()))?;
    Ok(())
}

impl Drop for Outputs {
    /// A command that failed leaves nothing partial behind.
    fn drop(&mut self) {
        if !self.committed {
            for (tmp, _, _) in &self.items {
                let _ = remove_any(tmp);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn when_partial_names_are_made_expect_the_extension_kept() {
        assert_eq!(
            partial_path(Path::new("a/trace.log")),
            Path::new("a/trace.partial.log")
        );
        assert_eq!(
            partial_path(Path::new("joints")),
            Path::new("joints.partial")
        );
    }

    #[test]
    fn when_dropped_without_commit_expect_the_old_output_untouched_and_no_partial_left() {
        let d = tempfile::tempdir().unwrap();
        let dest = d.path().join("x.log");
        std::fs::write(&dest, "old").unwrap();
        {
            let mut o = Outputs::new();
            let tmp = o.stage(&dest).unwrap();
            std::fs::write(&tmp, "new").unwrap();
        }
        assert_eq!(std::fs::read_to_string(&dest).unwrap(), "old");
        assert!(!partial_path(&dest).exists());
    }

    #[test]
    fn when_committed_expect_new_outputs_in_place_and_unproduced_ones_removed() {
        let d = tempfile::tempdir().unwrap();
        let (a, b) = (d.path().join("a.log"), d.path().join("b.png"));
        std::fs::write(&a, "old").unwrap();
        std::fs::write(&b, "stale").unwrap();
        let mut o = Outputs::new();
        let ta = o.stage(&a).unwrap();
        o.stage(&b).unwrap();
        std::fs::write(&ta, "new").unwrap();
        o.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "new");
        assert!(!b.exists());
    }

    #[test]
    fn when_files_are_merged_expect_same_names_replaced_and_others_kept() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path().join("j");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("a.csv"), "old").unwrap();
        std::fs::write(dir.join("mine.txt"), "keep").unwrap();
        let mut o = Outputs::new();
        let tmp = o.stage_files_in(&dir).unwrap();
        std::fs::write(tmp.join("a.csv"), "new").unwrap();
        o.commit().unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("a.csv")).unwrap(), "new");
        assert_eq!(
            std::fs::read_to_string(dir.join("mine.txt")).unwrap(),
            "keep"
        );
        assert!(!partial_path(&dir).exists());
    }

    #[test]
    fn when_output_is_an_input_or_its_folder_expect_refusal() {
        let d = tempfile::tempdir().unwrap();
        let i = d.path().join("in.csv");
        std::fs::write(&i, "x").unwrap();
        assert!(refuse_overwrite(&i, std::slice::from_ref(&i)).is_err());
        assert!(refuse_overwrite(d.path(), std::slice::from_ref(&i)).is_err());
        assert!(refuse_overwrite(&d.path().join("new"), &[i]).is_ok());
    }
}
