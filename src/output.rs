//! Outputs that never destroy good data: a file is written to a partial file beside its
//! destination and renamed into place only once it is complete, so a failed or killed write
//! (a full disk, a bad input found half way) leaves whatever was at the destination as it
//! was; and an output that is one of the command's inputs is refused before anything is
//! written.

use std::io;
use std::path::{Path, PathBuf};

/// A file being written for `dest`: write to `partial()`, then `commit()`. Dropped without a
/// commit, the partial file is removed and the destination is untouched.
#[derive(Debug)]
pub struct Staged {
    dest: PathBuf,
    partial: PathBuf,
    committed: bool,
}

impl Staged {
    /// The partial file for `dest`: `NAME.partial` in the same directory (a rename within a
    /// directory is atomic on POSIX file systems). It is not hidden: a recording whose writer
    /// was killed stays there under that name, for `spinrig recover`.
    pub fn new(dest: &Path) -> Self {
        let name = dest
            .file_name()
            .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
        let partial = dest.with_file_name(format!("{name}.partial"));
        Self {
            dest: dest.to_path_buf(),
            partial,
            committed: false,
        }
    }

    /// Where to write.
    pub fn partial(&self) -> &Path {
        &self.partial
    }

    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Puts the complete file in place of the destination.
    pub fn commit(mut self) -> io::Result<()> {
        std::fs::rename(&self.partial, &self.dest)?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            // nothing to keep: the destination still holds what it held
            let _ = std::fs::remove_file(&self.partial);
        }
    }
}

/// Files for a directory written together (the plots, whose libraries write a path they are
/// given and take the image format from its extension): each is written under its own name
/// into `DIR/.partial/`, and all are moved into `DIR` once every one is whole. Dropped
/// without a commit, the partial directory goes and `DIR` holds what it held.
#[derive(Debug)]
pub struct StagedDir {
    dest: PathBuf,
    partial: PathBuf,
    /// The files asked for, in order.
    names: Vec<String>,
    committed: bool,
}

impl StagedDir {
    pub fn new(dest: &Path) -> io::Result<Self> {
        std::fs::create_dir_all(dest)?;
        let partial = dest.join(".partial");
        std::fs::create_dir_all(&partial)?;
        Ok(Self {
            dest: dest.to_path_buf(),
            partial,
            names: Vec::new(),
            committed: false,
        })
    }

    /// Where to write the file `name` (it is moved into place by `commit`).
    pub fn path(&mut self, name: &str) -> PathBuf {
        self.names.push(name.to_string());
        self.partial.join(name)
    }

    /// Moves every file asked for into place; their destinations.
    pub fn commit(mut self) -> io::Result<Vec<PathBuf>> {
        let mut done = Vec::new();
        for name in &self.names {
            let dest = self.dest.join(name);
            std::fs::rename(self.partial.join(name), &dest)?;
            done.push(dest);
        }
        let _ = std::fs::remove_dir_all(&self.partial);
        self.committed = true;
        Ok(done)
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.partial);
        }
    }
}

/// Writes `bytes` to `dest` through a staged file.
pub fn write_staged(dest: &Path, bytes: &[u8]) -> io::Result<()> {
    let staged = Staged::new(dest);
    std::fs::write(staged.partial(), bytes)?;
    staged.commit()
}

/// Whether `output` is the same file as `input` (both existing, one file after links).
pub fn same_file(input: &Path, output: &Path) -> bool {
    match (input.canonicalize(), output.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_directory_of_files_is_put_in_place_whole_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let plots = dir.path().join("plots");
        std::fs::create_dir_all(&plots).unwrap();
        std::fs::write(plots.join("a.svg"), "good a").unwrap();
        {
            // a failure after the first file: nothing moves, nothing is left behind
            let mut staged = StagedDir::new(&plots).unwrap();
            std::fs::write(staged.path("a.svg"), "new a").unwrap();
        }
        assert_eq!(
            std::fs::read_to_string(plots.join("a.svg")).unwrap(),
            "good a"
        );
        assert!(!plots.join(".partial").exists());
        let mut staged = StagedDir::new(&plots).unwrap();
        std::fs::write(staged.path("a.svg"), "new a").unwrap();
        std::fs::write(staged.path("b.png"), "new b").unwrap();
        let done = staged.commit().unwrap();
        assert_eq!(done, [plots.join("a.svg"), plots.join("b.png")]);
        assert_eq!(
            std::fs::read_to_string(plots.join("a.svg")).unwrap(),
            "new a"
        );
        assert!(!plots.join(".partial").exists());
    }

    #[test]
    fn an_uncommitted_write_leaves_the_destination_as_it_was() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("good.mcap");
        std::fs::write(&dest, b"good data").unwrap();
        {
            let staged = Staged::new(&dest);
            std::fs::write(staged.partial(), b"half").unwrap();
            // dropped: a failure half way
        }
        assert_eq!(std::fs::read(&dest).unwrap(), b"good data");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        write_staged(&dest, b"new data").unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"new data");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn the_same_file_by_another_path_is_the_same() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.mcap");
        std::fs::write(&a, b"x").unwrap();
        let again = dir.path().join(".").join("a.mcap");
        assert!(same_file(&a, &again));
        assert!(!same_file(&a, &dir.path().join("b.mcap")));
    }
}
