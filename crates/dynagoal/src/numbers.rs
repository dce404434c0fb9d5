//! Numbers typed on the command line or read from action files (`env rollout`, `env render`,
//! `eval --start`): shared by those commands, so none of them imports another.

use anyhow::{Context, bail};
use std::io::BufRead;

/// Parses "1.0,2.0" or "1.0 2.0" into exactly `expected` numbers.
pub fn parse_numbers<T: std::str::FromStr>(
    text: &str,
    expected: Option<usize>,
    what: &str,
) -> anyhow::Result<Vec<T>> {
    let values = text
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|part| !part.is_empty())
        .map(|part| {
            part.parse::<T>()
                .map_err(|_| anyhow::anyhow!("{what}: {part:?} is not a number"))
        })
        .collect::<anyhow::Result<Vec<T>>>()?;
    if let Some(expected) = expected
        && values.len() != expected
    {
        bail!(
            "{what}: expected {expected} numbers, got {} in {text:?}",
            values.len()
        );
    }
    Ok(values)
}

pub fn read_actions(source: &str, action_dim: usize) -> anyhow::Result<Vec<Vec<f32>>> {
    let reader: Box<dyn BufRead> = if source == "-" {
        Box::new(std::io::stdin().lock())
    } else {
        let file = std::fs::File::open(source)
            .with_context(|| format!("cannot open action file {source}"))?;
        Box::new(std::io::BufReader::new(file))
    };
    let mut actions = Vec::new();
    for (number, line) in reader.lines().enumerate() {
        let line = line.with_context(|| format!("cannot read {source}"))?;
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        actions.push(parse_numbers(
            line,
            Some(action_dim),
            &format!("{source} line {}", number + 1),
        )?);
    }
    Ok(actions)
}
