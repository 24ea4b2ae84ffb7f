//! A run's files are its user's alone: the per-user runs root (0700, owned by us, not a link)
//! and iceoryx2's node-counter segment, which iceoryx2 would make world-writable.
//!
//! iceoryx2 0.10 creates `/dev/shm/<prefix><sha1>_node.<version>.global_mgmt` with
//! `enable_global_access(true)` (mode 0666) so that processes of several users can share one
//! domain. An MPL run is one user's, and another user who can write that segment (garbage
//! counter, truncation) can stop every later node creation of the run (restarts fail with
//! `UnableToGenerateUniqueNodeId`). So before the first node of a run exists, the launcher
//! creates the segment itself, through iceoryx2-cal's own storage with iceoryx2's own type
//! name and layout but without global access (mode 0600); iceoryx2 then opens that one. Every
//! process checks, before its node is created, that the run's segments are owned by its user
//! and not open to group or others, and refuses to join otherwise.

use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::Path;

use iceoryx2::config::Config;
use iceoryx2::prelude::{FileName, SemanticString};
use iceoryx2_bb_concurrency::atomic::AtomicU32;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::dynamic_storage::posix_shared_memory::{Builder, Storage};
use iceoryx2_cal::dynamic_storage::{
    DynamicStorage, DynamicStorageBuilder, DynamicStorageCreateError,
};
use iceoryx2_cal::named_concept::{
    NamedConceptBuilder, NamedConceptConfiguration, NamedConceptMgmt,
};

use crate::error::RuntimeError;
use crate::run::SHM_DIR;

/// iceoryx2's type name of its node-counter state: its storage's file name hashes it.
const COUNTER_TYPE: &str = "iceoryx2::node::global_management_segment::State";
/// The end of the node counter's file name (iceoryx2's `global_mgmt_suffix`).
const COUNTER_SUFFIX: &str = ".global_mgmt";
/// iceoryx2's storage name of the node counter.
const COUNTER_NAME: &[u8] = b"node";

/// iceoryx2's node-counter state, field for field (`#[repr(C)] struct State { node_counter }`).
#[derive(Debug, Default)]
#[repr(C)]
struct NodeCounter {
    node_counter: AtomicU32,
}

// SAFETY: one atomic integer, no pointers: the same bytes mean the same in every process.
unsafe impl ZeroCopySend for NodeCounter {}

/// This process's user id.
pub fn uid() -> u32 {
    // SAFETY: getuid has no preconditions and cannot fail.
    unsafe { libc::getuid() }
}

pub(crate) fn refuse(path: &Path, reason: impl Into<String>) -> RuntimeError {
    RuntimeError::NotPrivate {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Checks that `path` (not followed if a link) is ours and closed to group and others.
fn check_private(path: &Path, meta: &std::fs::Metadata) -> Result<(), RuntimeError> {
    let me = uid();
    if meta.uid() != me {
        return Err(refuse(
            path,
            format!(
                "it belongs to uid {}, not to you (uid {me}); another user made it, so this run \
                 cannot use it (remove it as that user or as root)",
                meta.uid()
            ),
        ));
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(refuse(
            path,
            format!("its mode is {mode:o}: group or others could read or change it (want 700/600)"),
        ));
    }
    Ok(())
}

/// Makes the per-user runs root if it is missing (0700) and checks that it is a directory of
/// ours that no one else can enter; never follows a link there.
pub fn ensure_dir(dir: &Path) -> Result<(), RuntimeError> {
    make_private_dir(dir, false)
}

/// As [`ensure_dir`] for a directory inside a private one: one of ours that is open to group
/// or others (iceoryx2 makes its root with the umask's mode when a plain iceoryx2 node comes
/// first) is closed to 0700 rather than refused, since no one else could have entered it.
pub fn ensure_inner_dir(dir: &Path) -> Result<(), RuntimeError> {
    make_private_dir(dir, true)
}

fn make_private_dir(dir: &Path, close: bool) -> Result<(), RuntimeError> {
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(refuse(dir, format!("it cannot be created: {e}"))),
    }
    let meta = std::fs::symlink_metadata(dir).map_err(|e| refuse(dir, e.to_string()))?;
    if !meta.file_type().is_dir() {
        return Err(refuse(
            dir,
            "it is not a directory (a link or a file is there)",
        ));
    }
    if close && meta.uid() == uid() && meta.permissions().mode() & 0o077 != 0 {
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
            .map_err(|e| refuse(dir, format!("it cannot be made private: {e}")))?;
        return Ok(());
    }
    check_private(dir, &meta)
}

/// Checks the run's node counter (`<prefix>…_node.<version>.global_mgmt`), the one
/// shared-memory file every node of the run opens by a name known in advance: ours, and closed
/// to group and others. Other names with the run's prefix are not judged: anyone may make a
/// name in `/dev/shm`, and iceoryx2 opens only segments whose random names its own nodes made.
pub fn check_segments(prefix: &str) -> Result<(), RuntimeError> {
    let counters = std::fs::read_dir(SHM_DIR)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| {
            let name = e.file_name();
            let name = name.to_string_lossy();
            name.starts_with(prefix) && name.ends_with(COUNTER_SUFFIX)
        });
    for f in counters {
        // A file removed meanwhile (a node of the run cleaning up) is no concern.
        if let Ok(meta) = std::fs::symlink_metadata(f.path()) {
            check_private(&f.path(), &meta)?;
        }
    }
    Ok(())
}

/// Creates the run's node-counter segment with mode 0600 before iceoryx2 can create it with
/// 0666; an existing one is left as it is (checked by [`check_segments`]).
pub fn create_node_counter(config: &Config) -> Result<(), RuntimeError> {
    let bad = |detail: String| refuse(Path::new(SHM_DIR), detail);
    let g = &config.global;
    let mut suffix = g.node.global_mgmt_suffix;
    let ver = iceoryx2_bb_elementary::package_version::PackageVersion::get();
    suffix
        .insert_bytes(
            0,
            format!(".{}_{}_{}", ver.major(), ver.minor(), ver.patch()).as_bytes(),
        )
        .map_err(|e| bad(format!("node-counter suffix: {e:?}")))?;
    let mut storage_config = <Storage<NodeCounter> as NamedConceptMgmt>::Configuration::default()
        .prefix(&g.prefix)
        .suffix(&suffix)
        .path_hint(g.root_path());
    // SAFETY: NodeCounter has iceoryx2's State layout (one AtomicU32, repr(C)), so the name
    // iceoryx2 derives from its type name describes the same bytes.
    unsafe {
        <Storage<NodeCounter> as DynamicStorage<NodeCounter>>::__internal_set_type_name_in_config(
            &mut storage_config,
            COUNTER_TYPE,
        );
    }
    let name = FileName::new(COUNTER_NAME).map_err(|e| bad(format!("{e:?}")))?;
    let created = Builder::<NodeCounter>::new(&name)
        .config(&storage_config)
        .has_ownership(false)
        .enable_global_access(false)
        .initializer(|state, _| {
            state.write(NodeCounter::default());
            true
        })
        .create();
    match created {
        Ok(_) => Ok(()),
        Err(DynamicStorageCreateError::AlreadyExists) => Ok(()),
        Err(e) => Err(bad(format!("cannot create the run's node counter: {e:?}"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mpl-private-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::remove_file(&d);
        d
    }

    #[test]
    fn a_missing_root_is_made_private() {
        let d = scratch("new");
        ensure_dir(&d).unwrap();
        let mode = std::fs::metadata(&d).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700);
        ensure_dir(&d).unwrap();
        std::fs::remove_dir(&d).unwrap();
    }

    #[test]
    fn a_link_an_open_directory_or_anothers_directory_is_refused() {
        let target = scratch("target");
        std::fs::create_dir(&target).unwrap();
        let link = scratch("link");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let e = ensure_dir(&link).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");

        std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = ensure_dir(&target).unwrap_err().to_string();
        assert!(e.contains("mode is 777"), "{e}");

        if uid() == 0 {
            std::fs::set_permissions(&target, std::fs::Permissions::from_mode(0o700)).unwrap();
            std::os::unix::fs::chown(&target, Some(65534), None).unwrap();
            let e = ensure_dir(&target).unwrap_err().to_string();
            assert!(e.contains("belongs to uid 65534"), "{e}");
        }
        std::fs::remove_file(&link).unwrap();
        std::fs::remove_dir(&target).unwrap();
    }
}
