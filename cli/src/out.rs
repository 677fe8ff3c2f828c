//! Outputs that a command owns, and that appear only when it succeeds.
//!
//! The rules (README, "Outputs"):
//!
//! - **Checked before any work.** Every output is staged before the command computes anything:
//!   staging checks the rules below and creates the partial file or folder, so a read-only folder
//!   or a name that cannot be used fails in the first millisecond, not after training.
//! - **Partial until done.** A file or folder is written beside its destination under a name marked
//!   `partial` with the process's id (`trace.log` → `trace.partial-PID.log`, `joints` →
//!   `joints.partial-PID`) and renamed into place when the command has produced all of it. A
//!   command that fails removes its partial outputs and leaves what existed untouched; one that is
//!   killed leaves them marked partial. A killed run's partial output is never in the next run's way
//!   (its id differs); the next run names it and leaves it to the user: a run removes only what it
//!   made itself.
//! - **A file output** never replaces a folder, and replaces an existing file only with `--force`.
//! - **A folder output** is smart5's whole: it carries a marker, `.smart5-output`, that lists every
//!   file the run wrote. An existing folder is used only if it is empty, or (with `--force`) if it
//!   holds nothing but what its marker lists; a folder holding anything else is refused, whatever
//!   the flags, and smart5 never removes a file its marker does not list.
//! - **Inputs are never outputs.** An output equal to an input, above it (a folder holding an
//!   input) or inside it (in an input folder) is refused, as is a folder output at or above the
//!   current directory.

use crate::fail::{Fail, Result};
use std::path::{Component, Path, PathBuf};

/// The marker every output folder carries, listing the files smart5 wrote there.
pub const MARKER: &str = ".smart5-output";

/// The partial name of the output `dest` (a file or a folder) written by process `pid`:
/// `partial-PID` before its extension (`a/trace.log` → `a/trace.partial-4242.log`, `joints` →
/// `joints.partial-4242`).
pub fn partial_path(dest: &Path, pid: u32) -> PathBuf {
    let stem = dest
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let name = match dest.extension() {
        Some(e) => format!("{stem}.partial-{pid}.{}", e.to_string_lossy()),
        None => format!("{stem}.partial-{pid}"),
    };
    dest.with_file_name(name)
}

/// Partial outputs of `dest` that other runs left beside it ([`partial_path`] names with another
/// process's id), in name order.
pub fn leftover_partials(dest: &Path) -> Vec<PathBuf> {
    let ours = partial_path(dest, std::process::id());
    let (Some(stem), parent) = (dest.file_stem(), dest.parent()) else {
        return Vec::new();
    };
    let dir = match parent {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let (prefix, suffix) = (
        format!("{}.partial-", stem.to_string_lossy()),
        dest.extension()
            .map_or_else(String::new, |e| format!(".{}", e.to_string_lossy())),
    );
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let pid = name.strip_prefix(&prefix)?.strip_suffix(&suffix)?;
            (!pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
                .then(|| dest.with_file_name(&name))
        })
        .filter(|p| *p != ours)
        .collect();
    found.sort();
    found
}

/// Why the partial output `tmp` could not be created: in the way (it is there already: never
/// written over), or the system's error.
fn creation_failed(tmp: &Path, e: &std::io::Error) -> Fail {
    if e.kind() == std::io::ErrorKind::AlreadyExists {
        Fail::usage(format!(
            "{} is in the way of the partial output (an earlier run's, or yours); move it",
            tmp.display()
        ))
    } else {
        Fail::system(format!("cannot write {}: {e}", tmp.display()))
    }
}

/// Warn of every partial output of `dest` another run left ([`leftover_partials`]); they are kept.
fn name_leftovers(dest: &Path) {
    for old in leftover_partials(dest) {
        crate::term::warn(&format!(
            "{} looks like what an earlier run left of {} when it stopped before finishing; it is \
             kept: remove it when you no longer need it",
            old.display(),
            dest.display()
        ));
    }
}

/// `p` as an absolute path with symbolic links resolved as far as it exists, and `.` / `..`
/// applied to the rest by name.
pub fn resolve(p: &Path) -> PathBuf {
    let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let parts: Vec<Component<'_>> = abs.components().collect();
    for known in (1..=parts.len()).rev() {
        let Ok(mut out) = parts[..known].iter().collect::<PathBuf>().canonicalize() else {
            continue;
        };
        for c in &parts[known..] {
            match c {
                Component::ParentDir => {
                    out.pop();
                }
                Component::CurDir => {}
                c => out.push(c.as_os_str()),
            }
        }
        return out;
    }
    abs
}

/// What a folder holds: every file's path relative to it (sorted), and the folders without files.
fn listing(dir: &Path) -> std::io::Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let (mut files, mut empty) = (Vec::new(), Vec::new());
    let mut stack = vec![PathBuf::new()];
    while let Some(rel) = stack.pop() {
        let mut n = 0;
        for e in std::fs::read_dir(dir.join(&rel))? {
            let e = e?;
            n += 1;
            let r = rel.join(e.file_name());
            if e.file_type()?.is_dir() {
                stack.push(r);
            } else {
                files.push(r);
            }
        }
        if n == 0 && !rel.as_os_str().is_empty() {
            empty.push(rel);
        }
    }
    files.sort();
    Ok((files, empty))
}

/// The files a folder's marker lists (None: no marker, or not one of ours).
fn marked_files(dir: &Path) -> Option<Vec<PathBuf>> {
    let bytes = lfd::text::read_input_max(&dir.join(MARKER), 16 << 20).ok()?;
    let text = String::from_utf8(bytes).ok()?;
    let mut lines = text.lines();
    if !lines.next()?.starts_with("# smart5 ") {
        return None;
    }
    Some(
        lines
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(PathBuf::from)
            .collect(),
    )
}

fn marker_text(command: &str, files: &[PathBuf]) -> String {
    let mut t = format!(
        "# smart5 {command} wrote this folder. smart5 replaces it (with --force) only while it holds \
         nothing but these files; it never removes a file this list does not name.\n"
    );
    for f in files {
        t.push_str(&f.to_string_lossy());
        t.push('\n');
    }
    t
}

/// Why an existing folder cannot be an output, if it cannot: `None` when it is empty, or ours and
/// `force` is given.
fn folder_refusal(dir: &Path, force: bool) -> Option<String> {
    let (files, _) = match listing(dir) {
        Ok(l) => l,
        Err(e) => return Some(format!("cannot read {}: {e}", dir.display())),
    };
    if files.is_empty() {
        return None;
    }
    let Some(ours) = marked_files(dir) else {
        return Some(format!(
            "{} holds files smart5 did not write ({}); choose a new or empty folder",
            dir.display(),
            first_few(&files)
        ));
    };
    let foreign: Vec<PathBuf> = files
        .into_iter()
        .filter(|f| f != Path::new(MARKER) && !ours.contains(f))
        .collect();
    if !foreign.is_empty() {
        return Some(format!(
            "{} holds smart5's outputs of an earlier run and files smart5 did not write ({}); \
             choose a new or empty folder, or move those files out",
            dir.display(),
            first_few(&foreign)
        ));
    }
    (!force).then(|| {
        format!(
            "{} holds smart5's outputs of an earlier run; --force replaces them, or choose a new folder",
            dir.display()
        )
    })
}

fn first_few(files: &[PathBuf]) -> String {
    let mut s: Vec<String> = files
        .iter()
        .take(3)
        .map(|f| f.display().to_string())
        .collect();
    if files.len() > 3 {
        s.push(format!("and {} more", files.len() - 3));
    }
    s.join(", ")
}

/// One staged output.
#[derive(Debug)]
enum Item {
    /// A file written at `tmp`, renamed onto `dest`.
    File { tmp: PathBuf, dest: PathBuf },
    /// A folder written at `tmp`, marked by `command`, replacing `dest`.
    Folder {
        tmp: PathBuf,
        dest: PathBuf,
        command: String,
    },
}

/// The outputs of one command, staged until [`Outputs::commit`].
#[derive(Debug)]
pub struct Outputs {
    items: Vec<Item>,
    /// Every input, resolved.
    inputs: Vec<(PathBuf, PathBuf)>,
    force: bool,
    committed: bool,
    /// Folders staging created (deepest first per output): removed again, if empty, on failure.
    made: Vec<PathBuf>,
}

impl Outputs {
    /// No outputs yet; `inputs` are the files and folders the command reads (never outputs), `force`
    /// lets outputs replace smart5's own earlier ones.
    pub fn new(inputs: &[PathBuf], force: bool) -> Self {
        Self {
            items: Vec::new(),
            inputs: inputs.iter().map(|p| (p.clone(), resolve(p))).collect(),
            force,
            committed: false,
            made: Vec::new(),
        }
    }

    /// Refuse `dest` if it is an input, holds one, or lies in one.
    fn refuse_inputs(&self, dest: &Path, resolved: &Path) -> Result {
        for (given, i) in &self.inputs {
            let why = if i == resolved {
                "is"
            } else if i.starts_with(resolved) {
                "holds"
            } else if resolved.starts_with(i) {
                "lies inside"
            } else {
                continue;
            };
            return Err(Fail::usage(format!(
                "output {} {why} the input {}; choose an output apart from the inputs",
                dest.display(),
                given.display()
            )));
        }
        for (_, other) in self.items.iter().map(Item::paths) {
            let o = resolve(other);
            if o == resolved || o.starts_with(resolved) || resolved.starts_with(&o) {
                return Err(Fail::usage(format!(
                    "outputs {} and {} overlap; give them apart",
                    dest.display(),
                    other.display()
                )));
            }
        }
        Ok(())
    }

    /// Stage the file `dest`: returns the partial path to write it at (created empty now, so an
    /// unwritable folder fails before any work).
    pub fn file(&mut self, dest: &Path) -> Result<PathBuf> {
        let resolved = resolve(dest);
        self.refuse_inputs(dest, &resolved)?;
        match std::fs::metadata(dest) {
            Ok(m) if m.is_dir() => {
                return Err(Fail::usage(format!(
                    "output {} is a folder; give a file name",
                    dest.display()
                )));
            }
            Ok(_) if !self.force => {
                return Err(Fail::usage(format!(
                    "{} exists; --force replaces it, or choose another name",
                    dest.display()
                )));
            }
            _ => {}
        }
        let tmp = partial_path(dest, std::process::id());
        if tmp.is_dir() {
            return Err(Fail::usage(format!(
                "{} is a folder in the way of the partial output; move it",
                tmp.display()
            )));
        }
        name_leftovers(dest);
        let made = make_parent(dest)?;
        self.made.extend(made);
        // never a file that is there already: it may be the user's (the same process id of an
        // earlier boot, or a name of theirs), and the partial file is removed if the command fails
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| creation_failed(&tmp, &e))?;
        self.items.push(Item::File {
            tmp: tmp.clone(),
            dest: dest.to_path_buf(),
        });
        Ok(tmp)
    }

    /// Stage a figure's `STEM.png` and `STEM.svg`; returns the partial stem to draw at.
    pub fn figure(&mut self, stem: &Path) -> Result<PathBuf> {
        let png = self.file(&crate::plot::with_ext(stem, "png"))?;
        self.file(&crate::plot::with_ext(stem, "svg"))?;
        Ok(png.with_extension(""))
    }

    /// Stage the folder `dest`, wholly written by `command`: returns the partial folder to write in.
    pub fn folder(&mut self, dest: &Path, command: &str) -> Result<PathBuf> {
        let resolved = resolve(dest);
        if let Ok(cwd) = std::env::current_dir().map(|c| resolve(&c))
            && cwd.starts_with(&resolved)
        {
            return Err(Fail::usage(format!(
                "output folder {} is the current folder or holds it; choose a new folder",
                dest.display()
            )));
        }
        self.refuse_inputs(dest, &resolved)?;
        match std::fs::symlink_metadata(dest) {
            Ok(m) if m.file_type().is_symlink() => {
                return Err(Fail::usage(format!(
                    "output folder {} is a symbolic link; give the folder itself",
                    dest.display()
                )));
            }
            Ok(m) if !m.is_dir() => {
                return Err(Fail::usage(format!(
                    "output folder {} exists and is not a folder",
                    dest.display()
                )));
            }
            Ok(_) => {
                if let Some(why) = folder_refusal(dest, self.force) {
                    return Err(Fail::usage(why));
                }
            }
            Err(_) => {}
        }
        let tmp = partial_path(dest, std::process::id());
        name_leftovers(dest);
        let made = make_parent(dest)?;
        self.made.extend(made);
        // never a folder that is there already (the same process id of an earlier boot, or a
        // name of the user's): only one this run creates is ever removed
        std::fs::create_dir(&tmp)
            .map_err(|e| creation_failed(&tmp, &e))
            .and_then(|()| {
                std::fs::write(tmp.join(MARKER), marker_text(command, &[]))
                    .map_err(|e| Fail::system(format!("cannot write {}: {e}", tmp.display())))
            })?;
        self.items.push(Item::Folder {
            tmp: tmp.clone(),
            dest: dest.to_path_buf(),
            command: command.to_string(),
        });
        Ok(tmp)
    }

    /// Take over `other`'s staged outputs (staged under its own `force`).
    pub fn absorb(&mut self, mut other: Outputs) {
        self.items.append(&mut other.items);
        self.made.append(&mut other.made);
    }

    /// Move every staged output into place.
    pub fn commit(mut self) -> Result {
        self.committed = true;
        for item in &self.items {
            match item {
                Item::File { tmp, dest } => {
                    if dest.is_dir() {
                        return Err(Fail::system(format!(
                            "{} became a folder during the run; the output stays at {}",
                            dest.display(),
                            tmp.display()
                        )));
                    }
                    std::fs::rename(tmp, dest).map_err(|e| {
                        Fail::system(format!(
                            "cannot move {} to {}: {e}",
                            tmp.display(),
                            dest.display()
                        ))
                    })?;
                }
                Item::Folder { tmp, dest, command } => {
                    commit_folder(tmp, dest, command, self.force)?
                }
            }
        }
        Ok(())
    }
}

impl Item {
    fn paths(&self) -> (&Path, &Path) {
        match self {
            Item::File { tmp, dest } | Item::Folder { tmp, dest, .. } => (tmp, dest),
        }
    }
}

/// Create `dest`'s missing parent folders; returns those it created, deepest first.
fn make_parent(dest: &Path) -> Result<Vec<PathBuf>> {
    let Some(d) = dest.parent().filter(|d| !d.as_os_str().is_empty()) else {
        return Ok(Vec::new());
    };
    let created: Vec<PathBuf> = d
        .ancestors()
        .take_while(|a| !a.as_os_str().is_empty() && !a.exists())
        .map(Path::to_path_buf)
        .collect();
    std::fs::create_dir_all(d)
        .map_err(|e| Fail::system(format!("cannot create {}: {e}", d.display())))?;
    Ok(created)
}

/// Mark the partial folder `tmp` with its files and put it in the place of `dest`; an old `dest`
/// loses only the files its marker lists.
fn commit_folder(tmp: &Path, dest: &Path, command: &str, force: bool) -> Result {
    let sys = |what: &str, p: &Path, e: std::io::Error| {
        Fail::system(format!("{what} {}: {e}", p.display()))
    };
    let (mut files, _) = listing(tmp).map_err(|e| sys("cannot read", tmp, e))?;
    files.retain(|f| f != Path::new(MARKER));
    std::fs::write(tmp.join(MARKER), marker_text(command, &files))
        .map_err(|e| sys("cannot write", tmp, e))?;
    if !dest.exists() {
        return std::fs::rename(tmp, dest).map_err(|e| sys("cannot move the output to", dest, e));
    }
    // checked again: the folder may have changed while the command ran
    if let Some(why) = folder_refusal(dest, force) {
        return Err(Fail::usage(format!(
            "{why}; this run's output stays at {}",
            tmp.display()
        )));
    }
    let old = dest.with_file_name(format!(
        "{}.replaced",
        partial_path(dest, std::process::id())
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    ));
    let listed = marked_files(dest).unwrap_or_default();
    std::fs::rename(dest, &old).map_err(|e| sys("cannot move aside", dest, e))?;
    if let Err(e) = std::fs::rename(tmp, dest) {
        let _ = std::fs::rename(&old, dest);
        return Err(sys("cannot move the output to", dest, e));
    }
    // the old outputs: only what their marker lists, then the folders that are left empty
    for f in listed.iter().chain(std::iter::once(&PathBuf::from(MARKER))) {
        let _ = std::fs::remove_file(old.join(f));
    }
    let mut dirs: Vec<PathBuf> = listed
        .iter()
        .flat_map(|f| {
            f.ancestors()
                .skip(1)
                .map(Path::to_path_buf)
                .collect::<Vec<_>>()
        })
        .filter(|d| !d.as_os_str().is_empty())
        .collect();
    dirs.sort_by_key(|d| std::cmp::Reverse(d.components().count()));
    dirs.dedup();
    for d in dirs {
        let _ = std::fs::remove_dir(old.join(d));
    }
    if std::fs::remove_dir(&old).is_err() {
        crate::term::warn(&format!(
            "{} kept: it holds files smart5 did not write",
            old.display()
        ));
    }
    Ok(())
}

impl Drop for Outputs {
    /// A command that failed leaves nothing partial behind.
    fn drop(&mut self) {
        if !self.committed {
            for item in &self.items {
                match item {
                    Item::File { tmp, .. } => {
                        let _ = std::fs::remove_file(tmp);
                    }
                    Item::Folder { tmp, .. } => {
                        if marked_files(tmp).is_some() {
                            let _ = std::fs::remove_dir_all(tmp);
                        }
                    }
                }
            }
            for d in &self.made {
                let _ = std::fs::remove_dir(d);
            }
        }
    }
}

/// Refuse two outputs of one name: `names` pairs each output's file name with the input it comes
/// from.
pub fn refuse_same_names<'a>(names: impl IntoIterator<Item = (String, &'a Path)>) -> Result {
    let mut seen = std::collections::HashMap::new();
    for (name, from) in names {
        if let Some(first) = seen.insert(name.clone(), from) {
            return Err(Fail::usage(format!(
                "{} and {} would both be written as {name}; rename one of them",
                first.display(),
                from.display()
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(p: &Path, s: &str) {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, s).unwrap();
    }

    #[test]
    fn when_partial_names_are_made_expect_the_extension_kept() {
        assert_eq!(
            partial_path(Path::new("a/trace.log"), 42),
            Path::new("a/trace.partial-42.log")
        );
        assert_eq!(
            partial_path(Path::new("model"), 7),
            Path::new("model.partial-7")
        );
    }

    #[test]
    fn when_paths_are_resolved_expect_dot_dot_applied_past_what_exists() {
        let d = tempfile::tempdir().unwrap();
        let base = d.path().canonicalize().unwrap();
        assert_eq!(resolve(&d.path().join("a/../b")), base.join("b"));
        assert_eq!(resolve(&d.path().join("x/y/..")), base.join("x"));
        assert_eq!(resolve(d.path()), base);
    }

    #[test]
    fn when_dropped_without_commit_expect_the_old_output_untouched_and_no_partial_left() {
        let d = tempfile::tempdir().unwrap();
        let dest = d.path().join("x.log");
        std::fs::write(&dest, "old").unwrap();
        {
            let mut o = Outputs::new(&[], true);
            let tmp = o.file(&dest).unwrap();
            std::fs::write(&tmp, "new").unwrap();
            let f = o.folder(&d.path().join("f"), "test").unwrap();
            write(&f.join("a"), "x");
        }
        assert_eq!(std::fs::read_to_string(&dest).unwrap(), "old");
        assert!(!partial_path(&dest, std::process::id()).exists());
        assert!(!partial_path(&d.path().join("f"), std::process::id()).exists());
        // folders made for an output are removed with it
        {
            let mut o = Outputs::new(&[], false);
            o.file(&d.path().join("new/deeper/x.log")).unwrap();
            assert!(d.path().join("new/deeper").is_dir());
        }
        assert!(!d.path().join("new").exists());
    }

    #[test]
    fn when_a_file_has_the_partial_name_expect_it_refused_and_kept() {
        let d = tempfile::tempdir().unwrap();
        let dest = d.path().join("x.log");
        let ours = partial_path(&dest, std::process::id());
        std::fs::write(&ours, "a user's").unwrap();
        for force in [false, true] {
            let e = Outputs::new(&[], force).file(&dest).unwrap_err();
            assert!(e.message.contains("in the way"), "{e}");
        }
        assert_eq!(std::fs::read_to_string(&ours).unwrap(), "a user's");
        assert!(!dest.exists());
    }

    #[test]
    fn when_a_killed_run_left_a_partial_folder_expect_it_kept_whole_and_not_in_the_way() {
        let d = tempfile::tempdir().unwrap();
        let dest = d.path().join("out");
        // a killed run's partial folder, marked as smart5's, with its half-written file
        let other = partial_path(&dest, 0);
        write(&other.join("trace.log"), "half");
        std::fs::write(other.join(MARKER), marker_text("demo", &[])).unwrap();
        assert_eq!(leftover_partials(&dest), vec![other.clone()]);
        {
            let mut o = Outputs::new(&[], false);
            let tmp = o.folder(&dest, "demo").unwrap();
            write(&tmp.join("trace.log"), "whole");
            o.commit().unwrap();
        }
        assert_eq!(
            std::fs::read_to_string(dest.join("trace.log")).unwrap(),
            "whole"
        );
        assert_eq!(
            std::fs::read_to_string(other.join("trace.log")).unwrap(),
            "half"
        );
    }

    #[test]
    fn when_a_killed_run_left_a_partial_file_expect_it_named_kept_and_not_in_the_way() {
        let d = tempfile::tempdir().unwrap();
        let dest = d.path().join("x.log");
        // another process's partial (pid 0 is never a user process's), a name that only looks
        // like one, and another output's partial
        let other = partial_path(&dest, 0);
        let lookalike = d.path().join("x.partial-old.log");
        let unrelated = partial_path(&d.path().join("y.log"), 0);
        for p in [&other, &lookalike, &unrelated] {
            std::fs::write(p, "kept").unwrap();
        }
        assert_eq!(leftover_partials(&dest), vec![other.clone()]);
        {
            let mut o = Outputs::new(&[], false);
            let tmp = o.file(&dest).unwrap();
            std::fs::write(&tmp, "new").unwrap();
            o.commit().unwrap();
        }
        assert_eq!(std::fs::read_to_string(&dest).unwrap(), "new");
        for p in [&other, &lookalike, &unrelated] {
            assert_eq!(
                std::fs::read_to_string(p).unwrap(),
                "kept",
                "{}",
                p.display()
            );
        }
    }

    #[test]
    fn when_a_file_exists_expect_it_replaced_only_with_force_and_never_a_folder() {
        let d = tempfile::tempdir().unwrap();
        let f = d.path().join("m.s5gm");
        std::fs::write(&f, "old").unwrap();
        assert!(Outputs::new(&[], false).file(&f).is_err());
        let mut o = Outputs::new(&[], true);
        std::fs::write(o.file(&f).unwrap(), "new").unwrap();
        o.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&f).unwrap(), "new");
        let dir = d.path().join("dir");
        write(&dir.join("user.txt"), "mine");
        assert!(Outputs::new(&[], true).file(&dir).is_err());
        assert_eq!(
            std::fs::read_to_string(dir.join("user.txt")).unwrap(),
            "mine"
        );
    }

    #[test]
    fn when_a_folder_holds_a_users_files_expect_refusal_even_with_force() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path().join("out");
        write(&dir.join("notes.txt"), "mine");
        for force in [false, true] {
            let e = Outputs::new(&[], force).folder(&dir, "test").unwrap_err();
            assert!(e.message.contains("did not write"), "{e}");
        }
        // smart5's folder with a user's file added later: refused too, and the file kept
        std::fs::remove_file(dir.join("notes.txt")).unwrap();
        let mut o = Outputs::new(&[], false);
        write(&o.folder(&dir, "test").unwrap().join("a.csv"), "1");
        o.commit().unwrap();
        write(&dir.join("sub/notes.txt"), "mine");
        let e = Outputs::new(&[], true).folder(&dir, "test").unwrap_err();
        assert!(e.message.contains("sub/notes.txt"), "{e}");
    }

    #[test]
    fn when_smart5s_own_folder_is_replaced_expect_force_needed_and_no_stale_file_left() {
        let d = tempfile::tempdir().unwrap();
        let dir = d.path().join("out");
        let mut o = Outputs::new(&[], false);
        let t = o.folder(&dir, "test").unwrap();
        write(&t.join("a.csv"), "1");
        write(&t.join("sub/b.csv"), "2");
        o.commit().unwrap();
        let e = Outputs::new(&[], false).folder(&dir, "test").unwrap_err();
        assert!(e.message.contains("--force"), "{e}");
        let mut o = Outputs::new(&[], true);
        write(&o.folder(&dir, "test").unwrap().join("c.csv"), "3");
        o.commit().unwrap();
        let (files, _) = listing(&dir).unwrap();
        assert_eq!(files, [PathBuf::from(MARKER), PathBuf::from("c.csv")]);
        assert_eq!(marked_files(&dir).unwrap(), [PathBuf::from("c.csv")]);
        assert_eq!(
            std::fs::read_dir(d.path()).unwrap().count(),
            1,
            "nothing beside"
        );
    }

    #[test]
    fn when_an_output_is_at_above_or_inside_an_input_expect_refusal() {
        let d = tempfile::tempdir().unwrap();
        let inp = d.path().join("x/joints");
        write(&inp.join("a.csv"), "1");
        let file = inp.join("a.csv");
        let o = Outputs::new(&[inp.clone(), file.clone()], true);
        for (out, why) in [
            (d.path().join("x"), "holds"),
            (inp.clone(), "is"),
            (inp.join("sub"), "lies inside"),
            (d.path().join("x/joints/../joints"), "is"),
        ] {
            let e = Outputs::new(std::slice::from_ref(&inp), true)
                .folder(&out, "t")
                .unwrap_err();
            assert!(e.message.contains(why), "{}: {e}", out.display());
        }
        let mut o = o;
        assert!(o.file(&file).is_err());
        assert!(o.file(&inp.join("model.s5gm")).is_err());
        assert!(o.file(&d.path().join("model.s5gm")).is_ok());
    }

    #[test]
    fn when_two_outputs_share_a_name_expect_both_inputs_named() {
        let e = refuse_same_names([
            ("x.csv".to_string(), Path::new("a/x.csv")),
            ("x.csv".to_string(), Path::new("b/x.csv")),
        ])
        .unwrap_err();
        assert!(
            e.message.contains("a/x.csv") && e.message.contains("b/x.csv"),
            "{e}"
        );
    }
}
