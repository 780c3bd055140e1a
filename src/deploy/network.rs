//! The policy network of an exported stable-baselines3 `MlpPolicy`: `VecNormalize`'s
//! normalisation, the hidden layers, the action head and the deterministic action (the most
//! likely one), as `TrainedPolicy.predict` computes them.

use crate::deploy::artefact::{Activation, Layer, MlpSpec};
use crate::error::{Error, Result};
use crate::physics::valve::Valves;
use crate::task::config::ActionMode;

/// One checked linear layer, weights widened to f64 (exactly: every float32 is a float64).
#[derive(Debug, Clone, PartialEq)]
struct Dense {
    inputs: usize,
    outputs: usize,
    /// Input-major (torch's weight transposed), `weight[input * outputs + output]`, so that
    /// `apply` adds one input's column to every output at once, which the compiler vectorises.
    weight: Vec<f64>,
    bias: Vec<f64>,
}

impl Dense {
    fn new(layer: &Layer, inputs: usize, field: &str) -> Result<Self> {
        let outputs = layer.bias.len();
        if outputs == 0 || layer.weight.len() != outputs {
            return Err(Error::parameter(
                format!("{field}.weight"),
                format!("{} rows", layer.weight.len()),
                format!("one row per bias entry ({outputs}, at least 1)"),
            ));
        }
        for (row, values) in layer.weight.iter().enumerate() {
            if values.len() != inputs {
                return Err(Error::parameter(
                    format!("{field}.weight[{row}]"),
                    format!("{} entries", values.len()),
                    format!("{inputs} entries (the layer's inputs)"),
                ));
            }
        }
        let weight: Vec<f64> = (0..inputs)
            .flat_map(|input| layer.weight.iter().map(move |row| f64::from(row[input])))
            .collect();
        let bias: Vec<f64> = layer.bias.iter().map(|&b| f64::from(b)).collect();
        if let Some(bad) = weight.iter().chain(&bias).find(|value| !value.is_finite()) {
            return Err(Error::parameter(field, bad, "finite weights and biases"));
        }
        Ok(Dense {
            inputs,
            outputs,
            weight,
            bias,
        })
    }

    /// `output = weight @ input + bias`, in float64 (torch sums float32 in its own order; the
    /// decisions agree unless a logit sits within float32 rounding of its threshold).
    fn apply(&self, input: &[f64], output: &mut [f64]) {
        let output = &mut output[..self.outputs];
        output.copy_from_slice(&self.bias);
        for (column, &x) in self
            .weight
            .chunks_exact(self.outputs)
            .zip(&input[..self.inputs])
        {
            for (slot, &w) in output.iter_mut().zip(column) {
                *slot += w * x;
            }
        }
    }
}

/// The network and its normalisation, with scratch buffers so that a step allocates nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    mean: Vec<f64>,
    /// `sqrt(var + epsilon)`, computed once as numpy does per call (the same float64 value).
    deviation: Vec<f64>,
    clip: f64,
    activation: Activation,
    hidden: Vec<Dense>,
    head: Dense,
    action_mode: ActionMode,
    input: Vec<f64>,
    scratch: Vec<f64>,
}

impl Network {
    /// Checks `spec` against observations of `observation_size` entries and `action_mode`.
    pub fn new(spec: &MlpSpec, observation_size: usize, action_mode: ActionMode) -> Result<Self> {
        let normalization = &spec.normalization;
        for (field, values) in [("mean", &normalization.mean), ("var", &normalization.var)] {
            if values.len() != observation_size {
                return Err(Error::parameter(
                    format!("controller.normalization.{field}"),
                    format!("{} entries", values.len()),
                    format!("{observation_size} entries (the env's observation size)"),
                ));
            }
        }
        if let Some(bad) = normalization.mean.iter().find(|v| !v.is_finite()) {
            return Err(Error::parameter(
                "controller.normalization.mean",
                bad,
                "finite entries",
            ));
        }
        if let Some(bad) = normalization
            .var
            .iter()
            .find(|v| !(v.is_finite() && **v >= 0.0))
        {
            return Err(Error::parameter(
                "controller.normalization.var",
                bad,
                "finite entries >= 0",
            ));
        }
        crate::error::check_positive("controller.normalization.epsilon", normalization.epsilon)?;
        crate::error::check_positive("controller.normalization.clip", normalization.clip)?;
        let mut inputs = observation_size;
        let mut hidden = Vec::with_capacity(spec.layers.len());
        for (k, layer) in spec.layers.iter().enumerate() {
            let dense = Dense::new(layer, inputs, &format!("controller.layers[{k}]"))?;
            inputs = dense.outputs;
            hidden.push(dense);
        }
        let head = Dense::new(&spec.action_head, inputs, "controller.action_head")?;
        let logits = match action_mode {
            ActionMode::MultiBinary => 4,
            ActionMode::Discrete => 16,
        };
        if head.outputs != logits {
            return Err(Error::parameter(
                "controller.action_head.bias",
                format!("{} entries", head.outputs),
                format!("{logits} logits for action_mode {:?}", action_mode.name()),
            ));
        }
        let widest = hidden
            .iter()
            .map(|dense| dense.outputs)
            .chain([observation_size, logits])
            .max()
            .unwrap_or(logits);
        Ok(Network {
            mean: normalization.mean.clone(),
            deviation: normalization
                .var
                .iter()
                .map(|var| (var + normalization.epsilon).sqrt())
                .collect(),
            clip: normalization.clip,
            activation: spec.activation,
            hidden,
            head,
            action_mode,
            input: vec![0.0; widest],
            scratch: vec![0.0; widest],
        })
    }

    /// The deterministic valve states for one observation in the env's layout.
    pub fn act(&mut self, observation: &[f32]) -> Valves {
        // VecNormalize computes in float64 and the policy reads float32 (torch's `float()`).
        for ((slot, &value), (mean, deviation)) in self
            .input
            .iter_mut()
            .zip(observation)
            .zip(self.mean.iter().zip(&self.deviation))
        {
            let normalized = ((f64::from(value) - mean) / deviation).clamp(-self.clip, self.clip);
            *slot = f64::from(normalized as f32);
        }
        for dense in &self.hidden {
            dense.apply(&self.input, &mut self.scratch);
            for (slot, &value) in self.input.iter_mut().zip(&self.scratch[..dense.outputs]) {
                *slot = match self.activation {
                    Activation::Tanh => value.tanh(),
                    Activation::Relu => value.max(0.0),
                };
            }
        }
        self.head.apply(&self.input, &mut self.scratch);
        let logits = &self.scratch[..self.head.outputs];
        match self.action_mode {
            // SB3's Bernoulli mode: round(sigmoid(logit)) in float32, so a probability that
            // rounds to exactly 0.5 stays shut (round half to even).
            ActionMode::MultiBinary => Valves(std::array::from_fn(|j| {
                let probability = 1.0 / (1.0 + (-logits[j]).exp());
                probability as f32 > 0.5
            })),
            ActionMode::Discrete => {
                let mut best = 0;
                for (k, &logit) in logits.iter().enumerate() {
                    if logit > logits[best] {
                        best = k;
                    }
                }
                Valves(std::array::from_fn(|j| (best >> j) & 1 == 1))
            }
        }
    }
}
