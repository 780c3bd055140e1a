//! The exported controller's file: a JSON object with the env settings the controller was made
//! for (the observation's settings, the target settings a run replays, the rig the rig entries
//! describe) and the controller itself, a policy network or a PID.

use crate::control::settings::ControllerSettings;
use crate::error::{Error, Result};
use crate::task::config::EnvConfig;
use serde::{Deserialize, Serialize};

/// What the file's `format` field holds.
pub const FORMAT: &str = "mckibben-controller";
/// The layout's version, raised whenever a reader of an older version could misread a file.
pub const VERSION: u32 = 1;

/// One exported controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Artefact {
    /// `FORMAT`.
    pub format: String,
    /// `VERSION`.
    pub version: u32,
    /// The env settings (`EnvConfig`) of the observation the controller reads; its `rig` is the
    /// rig the rig entries describe (`observe_rig`) and its `target` what `mckibben run` tracks.
    pub env: EnvConfig,
    pub controller: ControllerSpec,
}

/// The controller: a policy network or the thesis's two PIDs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum ControllerSpec {
    Mlp(MlpSpec),
    Pid(PidSpec),
}

/// A stable-baselines3 `MlpPolicy`'s deterministic action path behind `VecNormalize`, or
/// sb3-contrib's `MlpLstmPolicy`'s (an LSTM between the normalisation and the hidden layers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpSpec {
    pub normalization: Normalization,
    /// `"tanh"` or `"relu"`, after every hidden layer (not after the action head).
    pub activation: Activation,
    /// The policy's LSTM (absent for an `MlpPolicy`): its output feeds `layers`; its state
    /// starts at zero each episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lstm: Option<LstmSpec>,
    /// The policy network's hidden layers, input first.
    pub layers: Vec<Layer>,
    /// The action head: 4 logits (one per valve, open when its probability `sigmoid(logit)`
    /// rounds to 1) for `"multibinary"`, 16 (one per valve combination, bit i = valve i, the
    /// largest wins) for `"discrete"`.
    pub action_head: Layer,
}

/// One torch `LSTM` layer of `hidden` units: `input` holds `weight_ih_l0` (`4 hidden` rows, one
/// per gate and unit, the gates in torch's order input, forget, cell, output) and `bias_ih_l0`;
/// `recurrent` holds `weight_hh_l0` (`4 hidden` rows of `hidden` entries) and `bias_hh_l0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LstmSpec {
    pub input: Layer,
    pub recurrent: Layer,
}

/// `VecNormalize`'s frozen observation statistics: an entry is
/// `clip((value - mean) / sqrt(var + epsilon), -clip, clip)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalization {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub epsilon: f64,
    pub clip: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    Tanh,
    Relu,
}

/// One linear layer, torch's layout: `output = weight @ input + bias`, `weight[output][input]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Layer {
    pub weight: Vec<Vec<f32>>,
    pub bias: Vec<f32>,
}

/// The thesis's two PIDs (`control::PidMemory`), as `PIDPolicy` and `mckibben tune` write them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidSpec {
    pub gains: PidGains,
    /// `PIDPolicy.settings`: every setting but the gains; a field left out (a PID file written
    /// before the field existed) takes `ControllerSettings`' default, as `PIDPolicy` does.
    pub settings: ControllerSettings,
}

/// The six gains by name (duty per rad, per rad s, per rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    pub kp_a: f64,
    pub ki_a: f64,
    pub kd_a: f64,
    pub kp_b: f64,
    pub ki_b: f64,
    pub kd_b: f64,
}

impl PidGains {
    /// The gains from `[kp_a, ki_a, kd_a, kp_b, ki_b, kd_b]` (`as_array`'s order).
    pub fn from_array([kp_a, ki_a, kd_a, kp_b, ki_b, kd_b]: [f64; 6]) -> Self {
        PidGains {
            kp_a,
            ki_a,
            kd_a,
            kp_b,
            ki_b,
            kd_b,
        }
    }
    pub fn as_array(&self) -> [f64; 6] {
        [
            self.kp_a, self.ki_a, self.kd_a, self.kp_b, self.ki_b, self.kd_b,
        ]
    }
}

impl Artefact {
    /// Reads an artefact from JSON text; a malformed file names the failing field's path.
    pub fn from_json(text: &str) -> Result<Self> {
        let mut deserializer = serde_json::Deserializer::from_str(text);
        let artefact: Artefact =
            serde_path_to_error::deserialize(&mut deserializer).map_err(|error| {
                Error::parameter(
                    format!("controller file field {}", error.path()),
                    error.inner(),
                    "as `mckibben export` writes it (docs/RIG.md)",
                )
            })?;
        artefact.check_header()?;
        Ok(artefact)
    }

    /// The artefact as pretty-printed JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("an artefact always serialises")
    }

    fn check_header(&self) -> Result<()> {
        if self.format != FORMAT {
            return Err(Error::parameter(
                "format",
                format!("{:?}", self.format),
                format!("{FORMAT:?}"),
            ));
        }
        if self.version != VERSION {
            return Err(Error::parameter(
                "version",
                self.version,
                format!("{VERSION} (this reader's version)"),
            ));
        }
        Ok(())
    }
}
