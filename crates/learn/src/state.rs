//! One component's checkpoint part, the same shape for an agent and a goal proposer: JSON for
//! the small values (step counts, a temperature, counters) and named f32 tensors for the large
//! ones (parameters, Adam moments, samples). Tensor names are global in the checkpoint, so each
//! component prefixes its own (`ddpg.`, `sac.`, `tqc.`; the checkpoint prefixes a proposer's
//! with `proposer.`). The network and Adam (de)serialisation every learner shares is here too.

use crate::nn::AdamState;
use serde::Serialize;
use serde::de::DeserializeOwned;

/// A component state that does not fit: a missing tensor or value, or one of the wrong size.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct StateError(pub String);

/// See the module docs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ComponentState {
    pub meta: serde_json::Value,
    pub tensors: Vec<(String, Vec<f32>)>,
}

impl ComponentState {
    /// `meta` as JSON beside `tensors`.
    pub fn new(meta: &impl Serialize, tensors: Vec<(String, Vec<f32>)>) -> Self {
        Self {
            meta: serde_json::to_value(meta).expect("plain data"),
            tensors,
        }
    }

    /// The JSON part as `T`; errors name `owner` (e.g. "DDF state").
    pub fn meta<T: DeserializeOwned>(&self, owner: &str) -> Result<T, StateError> {
        serde_json::from_value(self.meta.clone()).map_err(|e| StateError(format!("{owner}: {e}")))
    }

    /// The tensor called `name`, if there is one.
    pub fn find(&self, name: &str) -> Option<&[f32]> {
        self.tensors
            .iter()
            .find(|(candidate, _)| candidate == name)
            .map(|(_, values)| values.as_slice())
    }

    /// The tensor called `name`; an error names it when it is missing.
    pub fn tensor(&self, name: &str) -> Result<&[f32], StateError> {
        self.find(name)
            .ok_or_else(|| StateError(format!("no tensor {name}")))
    }

    /// The tensor called `name`, which must hold `expected` values.
    pub fn sized(&self, name: &str, expected: usize) -> Result<Vec<f32>, StateError> {
        let values = self.tensor(name)?;
        if values.len() == expected {
            Ok(values.to_vec())
        } else {
            Err(StateError(format!(
                "{name} has {} values, expected {expected}",
                values.len()
            )))
        }
    }

    /// The JSON number at `key`, as u64.
    pub fn count(&self, key: &str) -> Result<u64, StateError> {
        self.meta
            .get(key)
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| StateError(format!("no count {key}")))
    }

    /// The JSON number at `key`, as f32.
    pub fn number(&self, key: &str) -> Result<f32, StateError> {
        self.meta
            .get(key)
            .and_then(serde_json::Value::as_f64)
            .map(|value| value as f32)
            .ok_or_else(|| StateError(format!("no number {key}")))
    }

    /// Adds the tensor `name`.
    pub fn push(&mut self, name: impl Into<String>, values: &[f32]) {
        self.tensors.push((name.into(), values.to_vec()));
    }

    /// Adds an optimiser's moments as `{prefix}.first_moment` and `{prefix}.second_moment` (its
    /// step count belongs in the JSON part, where each component has always kept it).
    pub fn push_adam(&mut self, prefix: &str, adam: &AdamState) {
        self.push(format!("{prefix}.first_moment"), &adam.first_moment);
        self.push(format!("{prefix}.second_moment"), &adam.second_moment);
    }

    /// The optimiser [`Self::push_adam`] stored under `prefix`, at `step`, with `parameters`
    /// values per moment (`None`: any length, for a caller that checks them itself).
    pub fn adam(
        &self,
        prefix: &str,
        step: u64,
        parameters: Option<usize>,
    ) -> Result<AdamState, StateError> {
        let moment = |which: &str| {
            let name = format!("{prefix}.{which}");
            match parameters {
                Some(count) => self.sized(&name, count),
                None => self.tensor(&name).map(<[f32]>::to_vec),
            }
        };
        Ok(AdamState {
            step,
            first_moment: moment("first_moment")?,
            second_moment: moment("second_moment")?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_optimiser_round_trips_and_a_missing_or_resized_tensor_is_named() {
        let adam = AdamState {
            step: 7,
            first_moment: vec![1.0, 2.0],
            second_moment: vec![3.0, 4.0],
        };
        let mut state = ComponentState::new(&serde_json::json!({"step": 7}), Vec::new());
        state.push("net", &[0.5, 0.25]);
        state.push_adam("net_adam", &adam);
        let names: Vec<&str> = state
            .tensors
            .iter()
            .map(|(name, _)| name.as_str())
            .collect();
        assert_eq!(
            names,
            ["net", "net_adam.first_moment", "net_adam.second_moment"]
        );
        let step = state.count("step").unwrap();
        assert_eq!(state.adam("net_adam", step, Some(2)).unwrap(), adam);
        assert_eq!(state.adam("net_adam", step, None).unwrap(), adam);
        assert_eq!(
            state
                .adam("net_adam", step, Some(3))
                .unwrap_err()
                .to_string(),
            "net_adam.first_moment has 2 values, expected 3"
        );
        assert_eq!(
            state.sized("other", 2).unwrap_err().to_string(),
            "no tensor other"
        );
        assert_eq!(
            state.count("steps").unwrap_err().to_string(),
            "no count steps"
        );
    }
}
