//! One simulated apparatus: a validated rig, its state, the clock, the valves and the
//! sensors, with its own random number generator.

use crate::error::{Error, Result};
use crate::physics::gas::standard_litres;
use crate::physics::plant::{advance_lanes, RigLanes, State, Stepping};
use crate::physics::rig::{Noise, Rig, RigGeometry};
use crate::physics::sensor::{measure, Measurement};
use crate::physics::timing::{DelayLine, Delays};
use crate::physics::valve::{ValveModel, Valves};

pub use crate::physics::random::{generator, Generator};

/// Shortest and longest control period [s] (MODEL.md section 9).
pub const CONTROL_DT_RANGE: (f64, f64) = (1e-4, 1.0);
/// Shortest RK4 sub-step [s] (MODEL.md section 9).
pub const MIN_SUBSTEP: f64 = 1e-6;

/// Pressures may pass [0, supply] by this fraction of the supply (rounding) before a state
/// counts as a numerical error.
pub const PRESSURE_TOLERANCE: f64 = 1e-9;

fn speed_limit(geometry: &RigGeometry) -> f64 {
    crate::physics::stability::SPEED_MARGIN * crate::physics::stability::speed_bound(geometry)
}

/// Validates `control_dt` and `substep` and returns how to step.
pub fn stepping(valve_model: ValveModel, control_dt: f64, substep: f64) -> Result<Stepping> {
    let (shortest, longest) = CONTROL_DT_RANGE;
    if !(shortest..=longest).contains(&control_dt) {
        return Err(Error::parameter(
            "control_dt",
            control_dt,
            format!("in [{shortest}, {longest}] s"),
        ));
    }
    if !(substep.is_finite() && substep >= MIN_SUBSTEP) {
        return Err(Error::parameter(
            "substep",
            format!("{substep:?}"),
            format!("finite and >= {MIN_SUBSTEP:e} s"),
        ));
    }
    if substep > control_dt {
        return Err(Error::parameter(
            "substep",
            substep,
            format!("<= control_dt = {control_dt}"),
        ));
    }
    let ratio = control_dt / substep;
    let substeps = ratio.round();
    if (ratio - substeps).abs() > 1e-9 * ratio || substeps > 1e6 {
        return Err(Error::parameter(
            "substep",
            substep,
            format!("a whole fraction of control_dt = {control_dt} (control_dt / substep = {ratio} is not an integer)"),
        ));
    }
    Ok(Stepping {
        valve_model,
        control_dt,
        substeps: substeps as u32,
    })
}

/// One apparatus. Its fields are private so that the rig's gathered constants, the state and
/// the clock stay consistent (a rig changes only through `set_rig`, which re-derives them).
#[derive(Debug, Clone)]
pub struct Simulator {
    geometry: RigGeometry,
    /// `geometry`'s constants as the plant kernel reads them (one lane), derived once per rig.
    constants: RigLanes<1>,
    /// How many times the rig was replaced, so that a batch that gathered it with other lanes'
    /// rigs can tell when to gather again.
    rig_changes: u64,
    noise: Noise,
    stepping: Stepping,
    /// |omega| above this [rad/s] has left the physics (`stability::speed_bound` x margin).
    speed_limit: f64,
    state: State,
    /// Valve states applied during the last control step.
    valves: Valves,
    /// Control steps since reset.
    steps: u64,
    /// Sensor latency and command delay (all zero unless `set_delays`).
    delays: Delays,
    /// The readings a latency of `delays.sensor_latency_steps` holds back.
    readings: DelayLine,
    rng: Generator,
}

impl Simulator {
    pub fn new(
        rig: &Rig,
        valve_model: ValveModel,
        noise: Noise,
        control_dt: f64,
        substep: f64,
        seed: Option<u64>,
    ) -> Result<Self> {
        let geometry = rig.geometry()?;
        noise.validate()?;
        let stepping = stepping(valve_model, control_dt, substep)?;
        if valve_model == ValveModel::Orifice && rig.valve_delay > control_dt {
            return Err(Error::parameter(
                "Rig.valve_delay",
                rig.valve_delay,
                format!("in [0, control_dt = {control_dt}]"),
            ));
        }
        Ok(Simulator {
            state: State::at_rest(&geometry),
            constants: RigLanes::gather([&geometry]),
            rig_changes: 0,
            speed_limit: speed_limit(&geometry),
            geometry,
            noise,
            stepping,
            valves: Valves::default(),
            steps: 0,
            delays: Delays::default(),
            readings: DelayLine::new(0),
            rng: generator(seed),
        })
    }

    /// Replaces the sensor latency and command delay, checked against the control period
    /// and the orifice model's valve delay (a refusal changes nothing); the caller restarts.
    pub fn set_delays(&mut self, delays: Delays) -> Result<()> {
        delays.validate(
            self.stepping.control_dt,
            self.stepping.valve_model,
            self.geometry.rig.valve_delay,
        )?;
        self.delays = delays;
        self.readings = DelayLine::new(delays.sensor_latency_steps);
        Ok(())
    }

    /// `set_delays` on a new simulator.
    pub fn with_delays(mut self, delays: Delays) -> Result<Self> {
        self.set_delays(delays)?;
        Ok(self)
    }

    pub fn delays(&self) -> &Delays {
        &self.delays
    }

    /// The validated rig and its derived constants.
    pub fn geometry(&self) -> &RigGeometry {
        &self.geometry
    }
    pub fn noise(&self) -> &Noise {
        &self.noise
    }
    pub fn stepping(&self) -> &Stepping {
        &self.stepping
    }
    /// The true state.
    pub fn state(&self) -> &State {
        &self.state
    }
    /// Valve states applied during the last control step.
    pub fn valves(&self) -> Valves {
        self.valves
    }
    /// Control steps since reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// How many times `set_rig` replaced the rig.
    pub fn rig_changes(&self) -> u64 {
        self.rig_changes
    }

    /// The largest |omega| [rad/s] a state may have before it counts as a numerical error.
    pub fn speed_limit(&self) -> f64 {
        self.speed_limit
    }

    /// Whether the state is finite and within the physical bounds (MODEL.md section 9):
    /// |omega| at most `speed_limit`, both pressures in [0, supply] up to a rounding
    /// tolerance of 1e-9 of the supply.
    pub fn state_is_physical(&self) -> bool {
        let state = &self.state;
        let supply = self.geometry.rig.supply_pressure;
        let tolerance = PRESSURE_TOLERANCE * supply;
        let pressure_ok = |p: f64| p >= -tolerance && p <= supply + tolerance;
        state.is_finite()
            && state.omega.abs() <= self.speed_limit
            && pressure_ok(state.pressure1)
            && pressure_ok(state.pressure2)
    }

    /// Elapsed simulated time since reset [s].
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.stepping.control_dt
    }

    /// Air drawn from the supply since reset [standard litres].
    pub fn air_used(&self) -> f64 {
        standard_litres(self.state.air_mass)
    }

    /// Back to rest; reseeds the generator when a seed is given.
    pub fn reset(&mut self, seed: Option<u64>) -> Measurement {
        if let Some(seed) = seed {
            self.rng = generator(Some(seed));
        }
        self.restart()
    }

    /// Back to rest, keeping the generator's stream (an unseeded reset).
    pub fn restart(&mut self) -> Measurement {
        self.state = State::at_rest(&self.geometry);
        self.valves = Valves::default();
        self.steps = 0;
        self.readings.clear();
        self.measure()
    }

    /// Replaces the valve model (an episode's draw, `Randomization::orifice_probability`);
    /// the control period and sub-steps stay. The caller checked that the sub-step resolves
    /// the rigs under it and that the orifice model's valve delay and the command delay fit
    /// the control period (`EnvConfig::validate`), and restarts.
    pub fn set_valve_model(&mut self, valve_model: ValveModel) {
        self.stepping.valve_model = valve_model;
    }

    /// Replaces the rig (for domain randomisation) and noise; the caller restarts.
    pub fn set_rig(&mut self, geometry: RigGeometry, noise: Noise) {
        self.constants = RigLanes::gather([&geometry]);
        self.speed_limit = speed_limit(&geometry);
        self.geometry = geometry;
        self.noise = noise;
        self.rig_changes += 1;
    }

    /// Reads the sensors and returns what the controller sees: this reading, or with a sensor
    /// latency of k steps the reading of k calls ago (each call is one period's reading).
    pub fn measure(&mut self) -> Measurement {
        let reading = measure(&self.state, &self.noise, &mut self.rng);
        self.readings.read(reading)
    }

    /// This control step's command delay [s] (`Delays::draw_command_delay`, from this
    /// simulator's generator): drawn once per step, before the physics, by `step` or, for a
    /// batch's lanes stepped together, by the batch.
    pub(crate) fn draw_command_delay(&mut self) -> f64 {
        self.delays.draw_command_delay(&mut self.rng)
    }

    /// Applies `valves` for one control step and returns the measurement at its end.
    pub fn step(&mut self, valves: Valves) -> Measurement {
        let command_delay = self.draw_command_delay();
        advance_lanes(
            &self.constants,
            &self.stepping,
            std::array::from_mut(&mut self.state),
            &[self.valves],
            &[valves],
            &[command_delay],
        );
        self.complete_step(valves)
    }

    /// A control step whose physics ran elsewhere (a batch's lanes in lockstep): `state` is
    /// the plant's state after applying `valves` from this simulator's state, with the
    /// command delay `draw_command_delay` gave. Returns the measurement at its end.
    pub(crate) fn step_to(&mut self, valves: Valves, state: State) -> Measurement {
        self.state = state;
        self.complete_step(valves)
    }

    /// The bookkeeping after the physics of a step: the valves become the applied ones, the
    /// clock ticks, the sensors read.
    fn complete_step(&mut self, valves: Valves) -> Measurement {
        self.valves = valves;
        self.steps += 1;
        self.measure()
    }

    /// Test hook: poisons the state, as a diverging integration would.
    pub fn force_nonfinite(&mut self) {
        self.state.theta = f64::NAN;
    }

    pub fn rng(&mut self) -> &mut Generator {
        &mut self.rng
    }
}
