//! A training run on disk. For `--out policy.json`:
//!
//! - `policy.json`: the trained policy, written once, when training is complete (a
//!   file there is always a finished policy, so `eval` and `load_policy` never fly an
//!   unfinished one unknowingly);
//! - `policy.json.ckpt`: the checkpoint, a policy file of the same form rewritten after
//!   the pre-training and every cycle but the last, removed once `policy.json` is
//!   written; `--resume` continues from it;
//! - `policy.json.lock`: the advisory lock a run holds from start to end, so that a
//!   second run on the same `--out` stops at once instead of interleaving checkpoints.
//!
//! Every file is written whole or not at all, and a run whose write fails (a full disk)
//! stops at that cycle with the last good checkpoint in place.

use std::ffi::OsString;
use std::io;
use std::path::{Path, PathBuf};

use f8_plant::EnvSpec;

use crate::config::TrainConfig;
use crate::policy::{CycleRecord, PolicyError, PolicyFile};
use crate::store::{self, LockError, RunLock, MAX_NAME_BYTES};
use crate::train::{check_sizes, TrainError, Trainer};

/// The files of a run, named after its policy file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunFiles {
    pub policy: PathBuf,
    pub checkpoint: PathBuf,
    pub lock: PathBuf,
}

impl RunFiles {
    pub fn of(policy: &Path) -> RunFiles {
        let beside = |ext: &str| {
            let mut name = OsString::from(policy.as_os_str());
            name.push(ext);
            PathBuf::from(name)
        };
        RunFiles {
            policy: policy.to_path_buf(),
            checkpoint: beside(".ckpt"),
            lock: beside(".lock"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Lock(#[from] LockError),
    /// A checkpoint that cannot be read or is invalid, or a write that failed.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    #[error(transparent)]
    Train(#[from] TrainError),
    #[error(
        "nothing to resume: neither a checkpoint {} nor a policy {} exists",
        files.checkpoint.display(),
        files.policy.display()
    )]
    NothingToResume { files: RunFiles },
    #[error(
        "--out {}: a name of at most {} bytes leaves room for its checkpoint and lock \
         names (.ckpt, .lock)",
        path.display(),
        MAX_NAME_BYTES - 5
    )]
    NameTooLong { path: PathBuf },
    #[error("cannot remove the checkpoint {} of the finished run: {source}", path.display())]
    RemoveCheckpoint {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
}

/// How a run writes a file: [`store::write_atomically`], or in tests a writer that fails
/// on cue.
pub type Writer = Box<dyn FnMut(&Path, &[u8]) -> io::Result<()>>;

/// A run holding its lock.
pub struct Run {
    files: RunFiles,
    _lock: RunLock,
    write: Writer,
}

impl Run {
    /// Takes the lock of the run of `policy` (making its folders first), and clears the
    /// temporary files a killed run may have left.
    pub fn open(policy: &Path) -> Result<Run, RunError> {
        if policy
            .file_name()
            .is_some_and(|n| n.len() + ".ckpt".len() > MAX_NAME_BYTES)
        {
            return Err(RunError::NameTooLong {
                path: policy.to_path_buf(),
            });
        }
        let files = RunFiles::of(policy);
        // Before anything is made or trained: a symlink or device at --out would only
        // be refused at the end.
        for path in [&files.policy, &files.checkpoint, &files.lock] {
            store::check_target(path).map_err(|source| PolicyError::Write {
                path: path.clone(),
                source,
            })?;
        }
        let lock_error = |source| LockError::Io {
            path: files.lock.clone(),
            source,
        };
        if let Some(dir) = policy.parent().filter(|d| !d.as_os_str().is_empty()) {
            store::make_folder(dir).map_err(lock_error)?;
        }
        let lock = RunLock::acquire(&files.lock)?;
        store::remove_temporaries_of(&[&files.policy, &files.checkpoint]).map_err(lock_error)?;
        Ok(Run {
            files,
            _lock: lock,
            write: Box::new(store::write_atomically),
        })
    }

    /// The same run writing through `write` (tests: a disk that fills up).
    pub fn with_writer(self, write: Writer) -> Run {
        Run { write, ..self }
    }

    pub fn files(&self) -> &RunFiles {
        &self.files
    }

    /// The checkpoint of an interrupted run, if there is one.
    pub fn checkpoint(&self) -> Result<Option<PolicyFile>, RunError> {
        read_if_there(&self.files.checkpoint)
    }

    /// What `--resume` continues: the checkpoint; without one, the policy file (finished,
    /// or an unfinished one written by a build that kept the checkpoint in it).
    pub fn resume_from(&self) -> Result<(PathBuf, PolicyFile), RunError> {
        for path in [&self.files.checkpoint, &self.files.policy] {
            if let Some(file) = read_if_there(path)? {
                return Ok((path.clone(), file));
            }
        }
        Err(RunError::NothingToResume {
            files: self.files.clone(),
        })
    }

    /// Pre-trains a fresh trainer and writes its first checkpoint.
    pub fn start(
        &mut self,
        spec: &EnvSpec,
        config: &TrainConfig,
        seed: u64,
    ) -> Result<Trainer, RunError> {
        let trainer = Trainer::new(spec, config, seed)?;
        self.save(&self.files.checkpoint.clone(), &trainer.to_file())?;
        Ok(trainer)
    }

    /// The trainer of [`Run::resume_from`], and the file it came from.
    pub fn resume(&self) -> Result<(PathBuf, Trainer), RunError> {
        let (path, file) = self.resume_from()?;
        check_sizes(&file.spec, &file.config)?;
        match Trainer::from_file(file) {
            Ok(trainer) => Ok((path, trainer)),
            Err(source) => Err(RunError::Policy(PolicyError::Invalid {
                path,
                source: Box::new(source),
            })),
        }
    }

    /// Complete, and its policy file written: nothing left to do.
    pub fn is_finished(&self, trainer: &Trainer) -> bool {
        trainer.is_complete() && !self.files.checkpoint.exists()
    }

    /// Cycles until complete, a checkpoint after each; then the policy file, and the
    /// checkpoint is removed. The first failed write ends the run with that error.
    pub fn train(
        &mut self,
        trainer: &mut Trainer,
        mut on_cycle: impl FnMut(&Trainer, &CycleRecord),
    ) -> Result<(), RunError> {
        if self.is_finished(trainer) {
            return Ok(());
        }
        let checkpoint = self.files.checkpoint.clone();
        trainer.try_train(|t, r| {
            on_cycle(t, r);
            if t.is_complete() {
                // The policy file comes next; were it to fail, the checkpoint before
                // this cycle redoes it on --resume, bit for bit.
                Ok(())
            } else {
                self.save(&checkpoint, &t.to_file())
            }
        })?;
        self.save(&self.files.policy.clone(), &trainer.to_file())?;
        match std::fs::remove_file(&checkpoint) {
            Err(e) if e.kind() != io::ErrorKind::NotFound => Err(RunError::RemoveCheckpoint {
                path: checkpoint,
                source: e,
            }),
            _ => Ok(()),
        }
    }

    fn save(&mut self, path: &Path, file: &PolicyFile) -> Result<(), RunError> {
        (self.write)(path, file.to_json().as_bytes()).map_err(|source| {
            RunError::Policy(PolicyError::Write {
                path: path.to_path_buf(),
                source,
            })
        })
    }
}

fn read_if_there(path: &Path) -> Result<Option<PolicyFile>, RunError> {
    match PolicyFile::load(path) {
        Ok(file) => Ok(Some(file)),
        Err(PolicyError::Read { source, .. }) if source.kind() == io::ErrorKind::NotFound => {
            Ok(None)
        }
        Err(e) => Err(e.into()),
    }
}
