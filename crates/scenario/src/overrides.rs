//! `--set key.path=value` overrides: a dotted TOML path and a TOML value,
//! applied to the scenario's table before it is parsed and validated, so that
//! every key of the schema can be overridden and an error names the assignment.

use std::collections::BTreeMap;

use crate::schema::Scenario;
use crate::ScenarioError;

/// Applies `overrides` in order to `table`; returns the scenario they give and
/// the applied `key -> value` pairs. Each assignment must leave a well-formed
/// scenario, so that an error names the assignment that caused it.
pub(crate) fn apply(
    table: &mut toml::Table,
    overrides: &[String],
) -> Result<Option<(Scenario, BTreeMap<String, toml::Value>)>, ScenarioError> {
    let mut applied = BTreeMap::new();
    let mut scenario = None;
    for assignment in overrides {
        let (key, value) = parse_assignment(assignment)?;
        set_path(table, &key, value.clone()).map_err(|message| ScenarioError::Override {
            assignment: assignment.clone(),
            message,
        })?;
        scenario = Some(table.clone().try_into().map_err(|e: toml::de::Error| {
            ScenarioError::Override {
                assignment: assignment.clone(),
                message: format!("`{key}`: {}", e.message()),
            }
        })?);
        applied.insert(key, value);
    }
    Ok(scenario.map(|s| (s, applied)))
}

/// Splits `key.path=value` and parses the value as TOML.
fn parse_assignment(assignment: &str) -> Result<(String, toml::Value), ScenarioError> {
    let fail = |message: String| ScenarioError::Override {
        assignment: assignment.to_owned(),
        message,
    };
    let (key, value) = assignment
        .split_once('=')
        .ok_or_else(|| fail("expected key.path=value".into()))?;
    let key = key.trim();
    if key.is_empty()
        || key.split('.').any(|part| {
            part.is_empty() || !part.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        })
    {
        return Err(fail(format!(
            "`{key}` is not a dotted key (letters, digits and `_` separated by `.`)"
        )));
    }
    let document: toml::Table = toml::from_str(&format!("value = {value}")).map_err(|_| {
        fail(format!(
            "`{value}` is not a TOML value (strings need quotes, e.g. {key}='\"robust\"'; arrays: [1.0, 2.0])"
        ))
    })?;
    let value = document
        .get("value")
        .cloned()
        .ok_or_else(|| fail("missing value".into()))?;
    Ok((key.to_owned(), value))
}

/// Sets a dotted path in a TOML table, creating intermediate tables; refuses
/// to descend into a non-table.
fn set_path(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().expect("non-empty key");
    let mut current = table;
    let mut walked = String::new();
    for part in parts {
        if !walked.is_empty() {
            walked.push('.');
        }
        walked.push_str(part);
        let entry = current
            .entry(part.to_owned())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        current = entry
            .as_table_mut()
            .ok_or_else(|| format!("`{walked}` is a value, not a table"))?;
    }
    current.insert(last.to_owned(), value);
    Ok(())
}
