//! Start order of the services from their `depends_on` lists (dependencies first).

use std::path::Path;

use super::{ConfigError, LaunchFile};
use crate::registry::BUILT_IN;

/// Service names in an order where every service comes after its dependencies; ties follow
/// the natural order of the registry's [`BUILT_IN`] services, then user nodes by name. Fails on a missing dependency or a cycle.
pub fn start_order(path: &Path, text: &str, file: &LaunchFile) -> Result<Vec<String>, ConfigError> {
    let mut names: Vec<&str> = file.services.keys().map(|k| k.get_ref().as_str()).collect();
    names.sort_by_key(|n| {
        BUILT_IN
            .iter()
            .position(|k| k.name == *n)
            .unwrap_or(usize::MAX)
    });
    for (svc, section) in &file.services {
        for dep in &section.depends_on {
            if !names.contains(&dep.get_ref().as_str()) {
                return Err(ConfigError::at(
                    path,
                    text,
                    dep.span(),
                    &format!("services.{}.depends_on", svc.get_ref()),
                    format!(
                        "depends on '{}', which is not in [services]; listed: {}",
                        dep.get_ref(),
                        names.join(", ")
                    ),
                ));
            }
        }
    }
    let deps = |n: &str| -> Vec<String> {
        file.services
            .iter()
            .find(|(k, _)| k.get_ref() == n)
            .map(|(_, s)| s.depends_on.iter().map(|d| d.get_ref().clone()).collect())
            .unwrap_or_default()
    };
    let mut order: Vec<String> = Vec::new();
    while order.len() < names.len() {
        let next = names
            .iter()
            .find(|n| !order.iter().any(|o| o == *n) && deps(n).iter().all(|d| order.contains(d)));
        match next {
            Some(n) => order.push(n.to_string()),
            None => {
                let left: Vec<&str> = names
                    .iter()
                    .copied()
                    .filter(|n| !order.iter().any(|o| o == n))
                    .collect();
                let cycle = find_cycle(&left, &deps)
                    .unwrap_or_else(|| left.iter().map(|s| s.to_string()).collect());
                let first = file
                    .services
                    .keys()
                    .find(|k| *k.get_ref() == cycle[0])
                    .map(|k| k.span())
                    .unwrap_or(0..0);
                return Err(ConfigError::at(
                    path,
                    text,
                    first,
                    "depends_on",
                    format!("dependency cycle: {} -> {}", cycle.join(" -> "), cycle[0]),
                ));
            }
        }
    }
    Ok(order)
}

fn find_cycle(left: &[&str], deps: &dyn Fn(&str) -> Vec<String>) -> Option<Vec<String>> {
    for start in left {
        let mut path = vec![start.to_string()];
        let mut cur = start.to_string();
        for _ in 0..left.len() {
            let next = deps(&cur)
                .into_iter()
                .find(|d| left.contains(&d.as_str()))?;
            if let Some(pos) = path.iter().position(|p| *p == next) {
                return Some(path[pos..].to_vec());
            }
            path.push(next.clone());
            cur = next;
        }
    }
    None
}
