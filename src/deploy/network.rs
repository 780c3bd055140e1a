//! The policy network of an exported stable-baselines3 `MlpPolicy` (or sb3-contrib
//! `MlpLstmPolicy`): `VecNormalize`'s normalisation, the LSTM if any, the hidden layers, the
//! action head and the deterministic action (the most likely one), as `TrainedPolicy.predict`
//! computes them.

use crate::deploy::artefact::{Activation, Layer, LstmSpec, MlpSpec};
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

/// One LSTM layer and its state (`hidden`, `cell`), which `reset` clears.
#[derive(Debug, Clone, PartialEq)]
struct Lstm {
    input: Dense,
    recurrent: Dense,
    hidden: Vec<f64>,
    cell: Vec<f64>,
    gates: Vec<f64>,
    recurrent_gates: Vec<f64>,
}

impl Lstm {
    fn new(spec: &LstmSpec, inputs: usize) -> Result<Self> {
        let units = spec.recurrent.bias.len() / 4;
        if units == 0 || spec.recurrent.bias.len() != 4 * units {
            return Err(Error::parameter(
                "controller.lstm.recurrent.bias",
                format!("{} entries", spec.recurrent.bias.len()),
                "4 entries per unit (the input, forget, cell and output gates), at least 4",
            ));
        }
        let input = Dense::new(&spec.input, inputs, "controller.lstm.input")?;
        let recurrent = Dense::new(&spec.recurrent, units, "controller.lstm.recurrent")?;
        if input.outputs != 4 * units {
            return Err(Error::parameter(
                "controller.lstm.input.bias",
                format!("{} entries", input.outputs),
                format!(
                    "{} entries (4 per unit of controller.lstm.recurrent)",
                    4 * units
                ),
            ));
        }
        Ok(Lstm {
            input,
            recurrent,
            hidden: vec![0.0; units],
            cell: vec![0.0; units],
            gates: vec![0.0; 4 * units],
            recurrent_gates: vec![0.0; 4 * units],
        })
    }

    fn reset(&mut self) {
        self.hidden.fill(0.0);
        self.cell.fill(0.0);
    }

    /// One step of torch's LSTM cell on `input`; the new hidden state is the output. The state
    /// is kept in float32 values, as torch keeps it, so that the two do not drift apart over an
    /// episode.
    fn step(&mut self, input: &[f64]) -> &[f64] {
        self.input.apply(input, &mut self.gates);
        self.recurrent
            .apply(&self.hidden, &mut self.recurrent_gates);
        let units = self.hidden.len();
        let sigmoid = |x: f64| 1.0 / (1.0 + (-x).exp());
        for unit in 0..units {
            let gate =
                |k: usize| self.gates[k * units + unit] + self.recurrent_gates[k * units + unit];
            let (input_gate, forget_gate) = (sigmoid(gate(0)), sigmoid(gate(1)));
            let (cell_input, output_gate) = (gate(2).tanh(), sigmoid(gate(3)));
            let cell = forget_gate * self.cell[unit] + input_gate * cell_input;
            self.cell[unit] = f64::from(cell as f32);
            self.hidden[unit] = f64::from((output_gate * self.cell[unit].tanh()) as f32);
        }
        &self.hidden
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
    lstm: Option<Lstm>,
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
        let lstm = spec
            .lstm
            .as_ref()
            .map(|lstm| Lstm::new(lstm, observation_size))
            .transpose()?;
        let lstm_units = lstm.as_ref().map(|lstm| lstm.hidden.len());
        // The dense layers read the LSTM's output when there is one, else the observation.
        let mut inputs = lstm_units.unwrap_or(observation_size);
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
            .chain([observation_size, logits, lstm_units.unwrap_or(0)])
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
            lstm,
            hidden,
            head,
            action_mode,
            input: vec![0.0; widest],
            scratch: vec![0.0; widest],
        })
    }

    /// Clears the LSTM's state (an episode starts); a network without one has no state.
    pub fn reset(&mut self) {
        if let Some(lstm) = &mut self.lstm {
            lstm.reset();
        }
    }

    /// The deterministic valve states for one observation in the env's layout (the next step
    /// of the episode, for a network with an LSTM).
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
        if let Some(lstm) = &mut self.lstm {
            let output = lstm.step(&self.input[..observation.len()]);
            self.input[..output.len()].copy_from_slice(output);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn layer(weight: &[[f32; 2]], bias: &[f32]) -> Layer {
        Layer {
            weight: weight.iter().map(|row| row.to_vec()).collect(),
            bias: bias.to_vec(),
        }
    }

    /// A 2-input, 2-unit torch `LSTM` (weights multiples of 1/8, exact in float32 and in
    /// decimal) and its outputs for three inputs, as torch 2.16 computed them.
    #[test]
    fn the_lstm_steps_as_torch_and_restarts_from_zero_state() {
        let spec = LstmSpec {
            input: layer(
                &[
                    [-0.625, 0.875],
                    [1.0, 0.125],
                    [-0.25, -0.375],
                    [0.5, -0.375],
                    [-0.5, 0.75],
                    [1.5, 3.375],
                    [-1.5, -1.25],
                    [1.875, -0.5],
                ],
                &[0.0, 0.25, 0.0, -0.875, -1.125, -0.25, 0.25, -0.25],
            ),
            recurrent: layer(
                &[
                    [-0.625, 0.875],
                    [1.125, 1.25],
                    [-1.5, 2.625],
                    [-0.5, 0.375],
                    [-1.625, -0.5],
                    [-0.5, -0.5],
                    [-1.125, 1.125],
                    [-0.125, 0.75],
                ],
                &[2.0, 0.0, 0.125, -0.75, 1.125, 2.75, 0.125, -0.875],
            ),
        };
        let inputs = [[0.5, -1.0], [0.25, 0.75], [-1.5, 0.125]];
        let torch = [
            [-0.3412308394908905, -0.04667390510439873],
            [0.14368575811386108, 0.12718543410301208],
            [0.5858377814292908, 0.0034963409416377544],
        ];
        let mut lstm = Lstm::new(&spec, 2).expect("valid");
        for _episode in 0..2 {
            for (input, expected) in inputs.iter().zip(&torch) {
                let output = lstm.step(input);
                for (value, reference) in output.iter().zip(expected) {
                    // torch sums float32 in its own order: a few float32 roundings apart.
                    assert!(
                        (value - reference).abs() < 1e-6,
                        "{value} against torch's {reference}"
                    );
                }
            }
            lstm.reset();
        }
    }

    #[test]
    fn an_lstm_whose_sizes_disagree_is_refused_naming_the_field() {
        let square = |rows: usize| Layer {
            weight: vec![vec![0.5; 2]; rows],
            bias: vec![0.0; rows],
        };
        // (input rows, recurrent rows) for 2 inputs, and the field each mismatch is named by.
        for (input_rows, recurrent_rows, field) in [
            (6, 8, "controller.lstm.input.bias"),
            (8, 7, "controller.lstm.recurrent.bias"),
        ] {
            let spec = LstmSpec {
                input: square(input_rows),
                recurrent: square(recurrent_rows),
            };
            let error = Lstm::new(&spec, 2).expect_err("sizes that disagree");
            assert!(error.to_string().contains(field), "{error}");
        }
    }
}
