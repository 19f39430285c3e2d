//! Setting values in the file as written, by dotted key path, before it is resolved again.

use toml::Value;

use pwlctl_core::switch::{CriterionKind, EstimatorKind};

use super::keys::SwitchKey;

fn table<'a>(root: &'a mut Value, path: &[&str]) -> Option<&'a mut toml::Table> {
    let mut cur = root;
    for p in path {
        let t = cur.as_table_mut()?;
        cur = t
            .entry(p.to_string())
            .or_insert_with(|| Value::Table(toml::Table::new()));
    }
    cur.as_table_mut()
}

pub(super) fn set_path(root: &mut Value, path: &str, v: Value) -> Result<(), String> {
    let mut cur = root;
    let parts: Vec<&str> = path.split('.').collect();
    for (n, part) in parts.iter().enumerate() {
        let (name, idx) = match part.find('[') {
            Some(i) => {
                let k: usize = part[i + 1..part.len().saturating_sub(1)]
                    .parse()
                    .map_err(|_| format!("bad index in `{path}`"))?;
                (&part[..i], Some(k))
            }
            None => (*part, None),
        };
        let last = n + 1 == parts.len();
        let t = cur
            .as_table_mut()
            .ok_or_else(|| format!("`{path}`: `{name}` is not inside a table"))?;
        if last && idx.is_none() {
            t.insert(name.to_string(), v);
            return Ok(());
        }
        let next = t
            .entry(name.to_string())
            .or_insert_with(|| Value::Table(toml::Table::new()));
        cur = match idx {
            Some(k) => next
                .as_array_mut()
                .and_then(|a| a.get_mut(k))
                .ok_or_else(|| format!("`{path}`: no element {k} of `{name}`"))?,
            None => next,
        };
        if last {
            *cur = v;
            return Ok(());
        }
    }
    Ok(())
}

/// Switches the criterion to `name`, dropping the old criterion's keys and the stage settings
/// whose defaults depend on the criterion; nothing changes when it already is `name`.
pub(super) fn set_criterion(doc: &mut Value, name: CriterionKind) {
    if let Some(sw) = table(doc, &["controller", "switch"]) {
        let current = sw
            .get(SwitchKey::Criterion.name())
            .and_then(Value::as_str)
            .unwrap_or(CriterionKind::default().as_str());
        if current == name.as_str() {
            return;
        }
        for k in SwitchKey::ALL {
            if (!k.common() && !k.used_by(name, None)) || k.default_depends_on_criterion() {
                sw.remove(k.name());
            }
        }
        sw.insert(
            SwitchKey::Criterion.name().into(),
            Value::String(name.as_str().into()),
        );
    }
}

/// Sets the identifier's estimator, dropping the other estimator's keys.
pub(super) fn set_estimator(doc: &mut Value, e: EstimatorKind) {
    if let Some(sw) = table(doc, &["controller", "switch"]) {
        for k in SwitchKey::ALL {
            if !k.used_by(CriterionKind::Identifier, Some(e)) {
                sw.remove(k.name());
            }
        }
        sw.insert(
            SwitchKey::Estimator.name().into(),
            Value::String(e.as_str().into()),
        );
    }
}
