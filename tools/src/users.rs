//! `mpl users`: sample user files and check hand-written ones.

use std::path::Path;

use clap::Subcommand;
use mpl_oracle::{load_users, sample_users, save_users, Family, Split, UserType};

/// User-file commands.
#[derive(Subcommand)]
pub enum UsersCmd {
    /// Sample users into a user file.
    Sample {
        /// Sampler seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// How many users.
        #[arg(long)]
        count: usize,
        /// train, val or test.
        #[arg(long, default_value = "test")]
        split: String,
        /// v1 or v0.
        #[arg(long, default_value = "v1")]
        family: String,
        /// The file to write.
        #[arg(long)]
        out: std::path::PathBuf,
    },
    /// Check a user file: exit 0 with a summary per type, or exit 2 with the problem.
    Check {
        /// The user file.
        file: std::path::PathBuf,
    },
}

/// Runs a users command; returns the exit code.
pub fn run(cmd: UsersCmd) -> anyhow::Result<i32> {
    match cmd {
        UsersCmd::Sample {
            seed,
            count,
            split,
            family,
            out,
        } => {
            let Some(split) = Split::from_name(&split) else {
                eprintln!("error: --split {split:?} is not allowed; allowed: train, val, test");
                return Ok(2);
            };
            let family = match family.as_str() {
                "v1" => Family::V1,
                "v0" => Family::V0,
                other => {
                    eprintln!("error: --family {other:?} is not allowed; allowed: v0, v1");
                    return Ok(2);
                }
            };
            if count == 0 || count > 1_000_000 {
                eprintln!("error: --count {count} is out of range; allowed 1..=1000000");
                return Ok(2);
            }
            let users = sample_users(seed, split, family, count);
            save_users(&out, &users)?;
            eprintln!(
                "wrote {count} {} users (seed {seed}) to {}",
                split.name(),
                out.display()
            );
            Ok(0)
        }
        UsersCmd::Check { file } => check(&file),
    }
}

fn check(file: &Path) -> anyhow::Result<i32> {
    let users = match load_users(file) {
        Ok(u) => u,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(2);
        }
    };
    println!("{}: {} users", file.display(), users.len());
    for t in UserType::ALL {
        let of: Vec<_> = users.iter().filter(|u| u.user_type == t).collect();
        if of.is_empty() {
            println!("{:<10} 0 users", t.name());
            continue;
        }
        let a: Vec<f64> = of.iter().map(|u| u.a).collect();
        let c: Vec<f64> = of.iter().map(|u| u.c).collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (lo, hi) = a
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
                (l.min(*x), h.max(*x))
            });
        println!(
            "{:<10} {} users, a {lo:.2}..{hi:.2} (mean {:.2}), c mean {:.2}",
            t.name(),
            of.len(),
            mean(&a),
            mean(&c)
        );
    }
    Ok(0)
}
