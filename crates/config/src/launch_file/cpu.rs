//! Core pinning: `cpu = N` in a `[services.NAME]` section pins that service's process to CPU
//! N (sched_setaffinity in the service itself, before it opens any port).

use std::path::Path;

use toml::Spanned;

use super::{ConfigError, LaunchFile};

/// CPUs online on this machine (the allowed `cpu` values are 0..this).
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no memory effects.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    usize::try_from(n).unwrap_or(1).max(1)
}

/// Checks every `cpu` key: a CPU number of this machine.
pub fn validate(path: &Path, text: &str, f: &LaunchFile) -> Result<(), ConfigError> {
    let n = online_cpus();
    for (svc, section) in &f.services {
        let Some(cpu) = &section.cpu else { continue };
        let v = *cpu.get_ref();
        if v < 0 || v as u64 >= n as u64 {
            return Err(ConfigError::at(
                path,
                text,
                cpu.span(),
                &format!("services.{}.cpu", svc.get_ref()),
                format!(
                    "{v} is not a CPU of this machine; allowed 0..={} ({n} CPUs online)",
                    n - 1
                ),
            ));
        }
    }
    Ok(())
}

/// The CPU a service section asks for, if any (validated by [`validate`]).
pub fn requested(cpu: &Option<Spanned<i64>>) -> Option<usize> {
    cpu.as_ref().map(|c| *c.get_ref() as usize)
}

/// Pins the calling process (all its future threads) to `cpu`.
pub fn pin(cpu: usize) -> std::io::Result<()> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET stays within it for
    // cpu < CPU_SETSIZE (checked), and sched_setaffinity only reads it.
    unsafe {
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(std::io::Error::from_raw_os_error(libc::EINVAL));
        }
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(services: &str) -> Result<super::super::Loaded, ConfigError> {
        let text = format!("[services.physics]\n{services}\n");
        super::super::parse(Path::new("launch.toml"), &text, Path::new("."))
    }

    #[test]
    fn a_cpu_of_this_machine_is_accepted() {
        let l = parse("cpu = 0").unwrap();
        assert_eq!(requested(&l.service("physics").unwrap().cpu), Some(0));
    }

    #[test]
    fn a_cpu_out_of_range_names_file_line_field_and_allowed_values() {
        for bad in ["cpu = -1", "cpu = 4096"] {
            let e = parse(bad).unwrap_err();
            assert_eq!(e.line, 2, "{e}");
            assert_eq!(e.field, "services.physics.cpu");
            let text = e.to_string();
            assert!(text.starts_with("launch.toml:2:7:"), "{text}");
            assert!(text.contains("allowed 0..="), "{text}");
        }
    }

    #[test]
    fn pinning_to_an_allowed_cpu_restricts_the_affinity() {
        // In a thread of its own, so that the rest of the test process keeps every CPU.
        std::thread::spawn(|| {
            let before = mpl_runtime::latency::file::cpu_affinity();
            let cpu = *before.last().unwrap();
            pin(cpu).unwrap();
            assert_eq!(mpl_runtime::latency::file::cpu_affinity(), vec![cpu]);
        })
        .join()
        .unwrap();
    }
}
