//! N environments with one configuration, stepped into flat, caller-visible buffers.
//! From `PARALLEL_THRESHOLD` lanes up, the caller shares the lanes with helper threads
//! (rayon); each lane owns its generator,
//! so results do not depend on the thread count or on the batch size.

use crate::error::{Error, Result};
use crate::physics::plant::{advance_lanes, RigLanes, State};
use crate::physics::simulator::Simulator;
use crate::physics::valve::Valves;
use crate::task::env::{EndReason, Env, EnvConfig, StepOutcome};
use crate::task::reward::RewardWeights;
use std::sync::{Arc, Mutex, OnceLock};

/// Below this many lanes a helper thread's wake-up costs more than it saves: on the 2-core
/// machine of docs/PERFORMANCE.md, 256 lanes stepped in 72 us alone and 77 us shared,
/// 384 lanes in 107 us alone and 99 us shared.
pub const PARALLEL_THRESHOLD: usize = 384;
/// Lanes whose physics run together (`plant::advance_lanes`): one AVX2 register of f64.
const LOCKSTEP_LANES: usize = 4;

/// Lanes a thread takes at a time when a batch is shared out: about 20 us of work, so the
/// claims cost little, and whole cache lines of the outputs, so threads never write one line.
const LANES_PER_CLAIM: usize = 64;
// A claim holds whole lane groups, so that the groups' constants split with the lanes.
const _: () = assert!(LANES_PER_CLAIM.is_multiple_of(LOCKSTEP_LANES));

/// Consecutive lanes, their groups' constants, their actions and output slices, as the
/// iterators zip them.
type LaneSlices<'a> = (
    ((&'a mut [Env], &'a mut [GroupRigs]), &'a [Valves]),
    ((&'a mut [f32], &'a mut [f32]), &'a mut [LaneOutcome]),
);

/// The rig constants of one group of `LOCKSTEP_LANES` consecutive lanes, gathered side by
/// side for `plant::advance_lanes` and kept from reset to reset (a rig changes only there).
#[derive(Debug, Clone)]
struct GroupRigs {
    rigs: RigLanes<LOCKSTEP_LANES>,
    /// Each lane's `Simulator::rig_changes` when `rigs` was gathered.
    rig_changes: [u64; LOCKSTEP_LANES],
}

impl GroupRigs {
    fn gather(lanes: &[Env; LOCKSTEP_LANES]) -> Self {
        GroupRigs {
            rigs: RigLanes::gather(std::array::from_fn(|j| lanes[j].simulator().geometry())),
            rig_changes: lanes.each_ref().map(|lane| lane.simulator().rig_changes()),
        }
    }

    /// The group's constants, gathered again where a lane's rig changed since.
    fn current(&mut self, lanes: &[Env; LOCKSTEP_LANES]) -> &RigLanes<LOCKSTEP_LANES> {
        if lanes.each_ref().map(|lane| lane.simulator().rig_changes()) != self.rig_changes {
            *self = GroupRigs::gather(lanes);
        }
        &self.rigs
    }
}

/// What happens when a lane's episode ends.
/// Most lanes in one batch (MODEL.md section 9).
pub const MAX_LANES: usize = 65_536;
/// Most targets all lanes together hold (lanes x (episode steps + preview + 1)), 1 GiB of
/// f64: 65,536 lanes of 10^6-step episodes would ask for 524 GB at the first reset.
pub const MAX_BATCH_TARGETS: usize = 1 << 27;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Autoreset {
    /// Gymnasium's default: the next step resets the lane and ignores its action.
    NextStep,
    /// Stable-baselines3's: the lane resets in the same step; `final_observation` keeps the last one.
    SameStep,
    /// The caller resets lanes itself; stepping an ended lane is an error.
    Disabled,
}

impl Autoreset {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "next_step" => Ok(Autoreset::NextStep),
            "same_step" => Ok(Autoreset::SameStep),
            "disabled" => Ok(Autoreset::Disabled),
            other => Err(Error::parameter(
                "autoreset_mode",
                format!("{other:?}"),
                "\"next_step\", \"same_step\" or \"disabled\"",
            )),
        }
    }
}

/// One lane's result of a batch step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LaneOutcome {
    pub outcome: StepOutcome,
    /// Next-step mode: this step reset the lane and ignored its action.
    pub autoreset: bool,
}

pub struct Batch {
    lanes: Vec<Env>,
    /// One per whole group of `LOCKSTEP_LANES` lanes; a last, partial group steps lane by lane.
    groups: Vec<GroupRigs>,
    pub autoreset: Autoreset,
    observation_size: usize,
    /// Observations after the last step (or reset), lane-major.
    pub observations: Vec<f32>,
    /// Same-step mode: the observation that ended each finished lane's episode.
    pub final_observations: Vec<f32>,
    pub outcomes: Vec<LaneOutcome>,
}

impl Batch {
    /// `num_envs` lanes of `config`; every lane is checked before any memory is reserved.
    pub fn new(num_envs: usize, config: EnvConfig, autoreset: Autoreset) -> Result<Self> {
        if !(1..=MAX_LANES).contains(&num_envs) {
            return Err(Error::parameter(
                "num_envs",
                num_envs,
                format!("in [1, {MAX_LANES}]"),
            ));
        }
        let per_lane = config.episode_steps() + config.preview_steps + 1;
        if num_envs.saturating_mul(per_lane) > MAX_BATCH_TARGETS {
            return Err(Error::parameter(
                "num_envs",
                num_envs,
                format!(
                    "at most {} lanes for episodes of {} steps (all lanes' targets together at most \
                     {MAX_BATCH_TARGETS} values)",
                    MAX_BATCH_TARGETS / per_lane,
                    config.episode_steps()
                ),
            ));
        }
        let observation_size = config.observation_size();
        let config = Arc::new(config);
        let first = Env::new(Arc::clone(&config))?;
        let lanes = vec![first; num_envs];
        let groups = lanes
            .as_chunks::<LOCKSTEP_LANES>()
            .0
            .iter()
            .map(GroupRigs::gather)
            .collect();
        Ok(Batch {
            lanes,
            groups,
            autoreset,
            observation_size,
            observations: vec![0.0; num_envs * observation_size],
            final_observations: vec![0.0; num_envs * observation_size],
            outcomes: vec![LaneOutcome::default(); num_envs],
        })
    }

    pub fn num_envs(&self) -> usize {
        self.lanes.len()
    }
    pub fn observation_size(&self) -> usize {
        self.observation_size
    }
    pub fn lanes(&self) -> &[Env] {
        &self.lanes
    }
    /// Replaces every lane's reward weights from the next step on; the episodes in progress go
    /// on. Why: a price that changes as training goes (`TrainSettings.final_air_weight_factor`
    /// in Python) without rebuilding the lanes, which would cut their episodes short.
    pub fn set_reward_weights(&mut self, weights: RewardWeights) -> Result<()> {
        let config = Arc::new(self.lanes[0].config().with_reward_weights(weights)?);
        for lane in &mut self.lanes {
            lane.set_reward_config(Arc::clone(&config));
        }
        Ok(())
    }

    /// Test hook: poisons one lane's state so that its next step ends with a numerical error.
    pub fn force_nonfinite(&mut self, lane: usize) -> Result<()> {
        let count = self.lanes.len();
        let env = self
            .lanes
            .get_mut(lane)
            .ok_or_else(|| Error::parameter("lane", lane, format!("in [0, {count})")))?;
        env.force_nonfinite();
        Ok(())
    }

    /// Resets every lane whose entry of `seeds` is `Some(_)` or `None` (every lane); lanes with
    /// `mask[i] == false` are left alone.
    pub fn reset(&mut self, seeds: &[Option<u64>], mask: Option<&[bool]>) -> Result<()> {
        if seeds.len() != self.lanes.len() {
            return Err(Error::parameter(
                "seeds",
                seeds.len(),
                format!("one per lane ({})", self.lanes.len()),
            ));
        }
        let size = self.observation_size;
        for (index, (lane, observation)) in self
            .lanes
            .iter_mut()
            .zip(self.observations.chunks_mut(size))
            .enumerate()
        {
            if mask.is_none_or(|m| m[index]) {
                let info = lane.reset(seeds[index], observation)?;
                self.outcomes[index] = LaneOutcome {
                    outcome: StepOutcome {
                        info,
                        ..StepOutcome::default()
                    },
                    autoreset: false,
                };
            }
        }
        Ok(())
    }

    /// Steps every lane with its valves; results land in `observations`, `outcomes` and
    /// (same-step mode) `final_observations`.
    pub fn step(&mut self, actions: &[Valves]) -> Result<()> {
        let mut observations = std::mem::take(&mut self.observations);
        let mut final_observations = std::mem::take(&mut self.final_observations);
        let mut outcomes = std::mem::take(&mut self.outcomes);
        let result = self.step_into(
            actions,
            &mut observations,
            &mut final_observations,
            &mut outcomes,
        );
        self.observations = observations;
        self.final_observations = final_observations;
        self.outcomes = outcomes;
        result
    }

    /// Steps every lane, writing into caller-provided buffers: `observations` and
    /// `final_observations` of `num_envs * observation_size`, `outcomes` of `num_envs`.
    pub fn step_into(
        &mut self,
        actions: &[Valves],
        observations: &mut [f32],
        final_observations: &mut [f32],
        outcomes: &mut [LaneOutcome],
    ) -> Result<()> {
        let lanes = self.lanes.len();
        let size = self.observation_size;
        if actions.len() != lanes {
            return Err(Error::Action(format!(
                "expected {lanes} valve commands (one per lane), got {}",
                actions.len()
            )));
        }
        if observations.len() != lanes * size
            || final_observations.len() != lanes * size
            || outcomes.len() != lanes
        {
            return Err(Error::Usage(format!(
                "output buffers must hold {lanes} x {size} observations and {lanes} outcomes; got {}, {} and {}",
                observations.len(),
                final_observations.len(),
                outcomes.len()
            )));
        }
        let mode = self.autoreset;
        // All or nothing: with autoreset disabled an ended lane cannot step, and finding that
        // out in its group would leave the groups before it advanced. Every lane is checked
        // before any runs (in the other modes an ended lane resets instead).
        if mode == Autoreset::Disabled {
            if let Some(index) = self.lanes.iter().position(Env::is_done) {
                return Err(Error::Usage(format!(
                    "step() called with lane {index} ended (autoreset is disabled): call reset() \
                     for it first; no lane was stepped"
                )));
            }
        }
        let work = |slices: LaneSlices<'_>| step_lanes(slices, mode, size);
        if lanes >= PARALLEL_THRESHOLD && rayon::current_num_threads() > 1 {
            let claim = LANES_PER_CLAIM;
            let claims = self
                .lanes
                .chunks_mut(claim)
                // A last claim past the whole groups (a partial group alone) gets none.
                .zip(
                    self.groups
                        .chunks_mut(claim / LOCKSTEP_LANES)
                        .chain(std::iter::repeat_with(Default::default)),
                )
                .zip(actions.chunks(claim))
                .zip(
                    observations
                        .chunks_mut(claim * size)
                        .zip(final_observations.chunks_mut(claim * size))
                        .zip(outcomes.chunks_mut(claim)),
                );
            share_out(claims, work)
        } else {
            work((
                ((&mut self.lanes, &mut self.groups), actions),
                ((observations, final_observations), outcomes),
            ))
        }
    }
}

/// Steps consecutive lanes, `LOCKSTEP_LANES` at a time.
fn step_lanes(
    (((lanes, groups), actions), ((observations, final_observations), outcomes)): LaneSlices<'_>,
    mode: Autoreset,
    size: usize,
) -> Result<()> {
    let group = LOCKSTEP_LANES;
    for (index, (((lanes, actions), (observations, final_observations)), outcomes)) in lanes
        .chunks_mut(group)
        .zip(actions.chunks(group))
        .zip(
            observations
                .chunks_mut(group * size)
                .zip(final_observations.chunks_mut(group * size)),
        )
        .zip(outcomes.chunks_mut(group))
        .enumerate()
    {
        step_group(
            lanes,
            groups.get_mut(index),
            actions,
            observations,
            final_observations,
            outcomes,
            mode,
            size,
        )?;
    }
    Ok(())
}

/// Runs `drain` on this thread and on `helpers` tasks of `scope`'s pool.
fn drain_with_helpers<'scope>(
    scope: &rayon::Scope<'scope>,
    helpers: usize,
    drain: &'scope (impl Fn() + Sync),
) {
    for _ in 0..helpers {
        scope.spawn(move |_| drain());
    }
    drain();
}

/// Threads that help a caller from outside any rayon pool (Python's): one fewer than the
/// global pool's size (RAYON_NUM_THREADS or the core count), since the caller is one. Spare
/// idle threads would spin (`sched_yield`) against the working ones on every step.
fn helper_pool() -> &'static rayon::ThreadPool {
    static POOL: OnceLock<rayon::ThreadPool> = OnceLock::new();
    POOL.get_or_init(|| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(rayon::current_num_threads().saturating_sub(1).max(1))
            .thread_name(|index| format!("mckibben-batch-{index}"))
            .build()
            .expect("a thread pool")
    })
}

/// Runs `work` on every item of `items`, on this thread and on the rayon pool's others.
///
/// The calling thread works too, taking items one claim at a time from a shared iterator, as
/// the helpers do once they wake up. Compared with handing everything to the pool (rayon's
/// `par_iter`), this spares the caller's sleep and wake-up on every step, which cost about
/// 80 us per batch step here (a third of a 1024-lane step), and a helper that wakes late
/// only finds less left to do.
fn share_out<T: Send>(
    items: impl Iterator<Item = T> + Send,
    work: impl Fn(T) -> Result<()> + Sync,
) -> Result<()> {
    let queue = Mutex::new(items.fuse());
    let failure: Mutex<Option<Error>> = Mutex::new(None);
    let drain = || loop {
        let Some(item) = queue
            .lock()
            .expect("no panic while holding the queue")
            .next()
        else {
            return;
        };
        if let Err(error) = work(item) {
            failure
                .lock()
                .expect("no panic while holding the error")
                .get_or_insert(error);
            return;
        }
    };
    if rayon::current_thread_index().is_some() {
        // Already on a pool's thread (a caller's `ThreadPool::install`): share with its others.
        rayon::in_place_scope(|scope| {
            drain_with_helpers(scope, rayon::current_num_threads() - 1, &drain)
        });
    } else {
        let pool = helper_pool();
        pool.in_place_scope(|scope| drain_with_helpers(scope, pool.current_num_threads(), &drain));
    }
    match failure
        .into_inner()
        .expect("no panic while holding the error")
    {
        Some(error) => Err(error),
        None => Ok(()),
    }
}

/// Steps up to `LOCKSTEP_LANES` lanes (`rigs`: the group's constants, for a whole group).
/// Lanes due for a next-step autoreset reset instead; the others step, with their physics run
/// together in lockstep when all of them step (see `plant::advance_lanes`), else one by one.
/// Either way each lane's arithmetic is the same, so results do not depend on how lanes are
/// grouped.
#[allow(clippy::too_many_arguments)] // one group's slices of the batch's buffers
fn step_group(
    lanes: &mut [Env],
    rigs: Option<&mut GroupRigs>,
    actions: &[Valves],
    observations: &mut [f32],
    final_observations: &mut [f32],
    outcomes: &mut [LaneOutcome],
    mode: Autoreset,
    size: usize,
) -> Result<()> {
    let mut stepping = [false; LOCKSTEP_LANES];
    for (j, lane) in lanes.iter_mut().enumerate() {
        if lane.is_done() && mode == Autoreset::NextStep {
            let info = lane.reset(None, &mut observations[j * size..(j + 1) * size])?;
            outcomes[j] = LaneOutcome {
                outcome: StepOutcome {
                    info,
                    ..StepOutcome::default()
                },
                autoreset: true,
            };
        } else {
            // Checked before any lane's physics runs, so a failing step changes no lane.
            lane.ensure_running()?;
            stepping[j] = true;
        }
    }
    // The lanes' new states, where their physics ran together.
    let mut advanced: Option<[State; LOCKSTEP_LANES]> = None;
    if let (Some(rigs), Ok(group), Ok(commands)) = (
        rigs,
        <&mut [Env; LOCKSTEP_LANES]>::try_from(&mut *lanes),
        <&[Valves; LOCKSTEP_LANES]>::try_from(actions),
    ) {
        // Lanes step together under one valve model: a group whose lanes drew different ones
        // (`Randomization::orifice_probability`) steps one by one. Only the model can differ:
        // the control period and sub-steps are the batch's config.
        let model = group[0].simulator().stepping().valve_model;
        let one_model = group
            .iter()
            .all(|lane| lane.simulator().stepping().valve_model == model);
        if one_model && stepping.iter().all(|&steps| steps) {
            // Each lane's command delay from its own generator, as its `Simulator::step` draws it.
            let command_delays = std::array::from_fn(|j| group[j].draw_command_delay());
            let mut states = group.each_ref().map(|lane| *lane.simulator().state());
            let previous = group.each_ref().map(|lane| lane.simulator().valves());
            advance_lanes(
                rigs.current(group),
                group[0].simulator().stepping(),
                &mut states,
                &previous,
                commands,
                &command_delays,
            );
            advanced = Some(states);
        }
    }
    for (j, lane) in lanes.iter_mut().enumerate() {
        if !stepping[j] {
            continue;
        }
        let observation = &mut observations[j * size..(j + 1) * size];
        let outcome = match &advanced {
            Some(states) => lane.step_with(actions[j], observation, |simulator, valves| {
                simulator.step_to(valves, states[j])
            })?,
            None => lane.step_with(actions[j], observation, Simulator::step)?,
        };
        if mode == Autoreset::SameStep && outcome.reason != EndReason::None {
            final_observations[j * size..(j + 1) * size].copy_from_slice(observation);
            lane.reset(None, observation)?;
        }
        outcomes[j] = LaneOutcome {
            outcome,
            autoreset: false,
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// New reward weights price the next step's air at the new rate (on a randomised rig,
    /// per its muscle volume) and leave the physics and the other terms alone.
    #[test]
    fn new_reward_weights_price_the_next_step() {
        let mut config = EnvConfig::default().with_episode_steps(50);
        config.randomize = Some(Default::default());
        config.reward_weights.air_per_muscle_volume = true;
        let step_twice = |doubled: bool| {
            let mut batch = Batch::new(3, config.clone(), Autoreset::NextStep).expect("valid");
            batch
                .reset(&[Some(1), Some(2), Some(3)], None)
                .expect("reset");
            let filling = vec![Valves([true, false, true, false]); 3];
            batch.step(&filling).expect("step");
            if doubled {
                let weights = RewardWeights {
                    air: 2.0 * config.reward_weights.air,
                    ..config.reward_weights
                };
                batch.set_reward_weights(weights).expect("valid weights");
            }
            batch.step(&filling).expect("step");
            (batch.observations.clone(), batch.outcomes.clone())
        };
        let (observations, outcomes) = step_twice(false);
        let (doubled_observations, doubled_outcomes) = step_twice(true);
        assert_eq!(observations, doubled_observations);
        for (plain, doubled) in outcomes.iter().zip(&doubled_outcomes) {
            let (plain, doubled) = (&plain.outcome.info, &doubled.outcome.info);
            assert!(plain.terms.air < 0.0, "the filling step draws air");
            assert_eq!(doubled.terms.air, 2.0 * plain.terms.air);
            assert_eq!(doubled.terms.tracking, plain.terms.tracking);
            assert_eq!(doubled.terms.switch, plain.terms.switch);
        }
    }

    #[test]
    fn invalid_reward_weights_are_refused_by_name() {
        let mut batch = Batch::new(2, EnvConfig::default(), Autoreset::NextStep).expect("valid");
        let weights = RewardWeights {
            air: f64::NAN,
            ..RewardWeights::default()
        };
        let message = batch.set_reward_weights(weights).unwrap_err().to_string();
        assert!(message.contains("reward_weights.air"), "{message}");
        assert_eq!(
            batch.lanes()[0].config().reward_weights,
            RewardWeights::default()
        );
    }

    /// A shared-out batch whose last claim holds only a partial group still steps it, as a
    /// single env with the lane's seed would.
    #[test]
    fn a_last_claim_without_a_whole_group_steps() {
        let lanes = LANES_PER_CLAIM * (PARALLEL_THRESHOLD / LANES_PER_CLAIM + 1) + 2;
        let config = EnvConfig::default().with_episode_steps(5);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .expect("a pool");
        let mut batch = Batch::new(lanes, config.clone(), Autoreset::NextStep).expect("valid");
        let seeds: Vec<Option<u64>> = (0..lanes as u64).map(Some).collect();
        batch.reset(&seeds, None).expect("reset");
        let action = Valves([true, false, false, true]);
        pool.install(|| batch.step(&vec![action; lanes]))
            .expect("step");
        let mut env = Env::new(Arc::new(config)).expect("valid");
        let mut observation = vec![0.0; batch.observation_size()];
        env.reset(Some(lanes as u64 - 1), &mut observation)
            .expect("reset");
        let outcome = env.step(action, &mut observation).expect("step");
        let size = batch.observation_size();
        assert_eq!(&batch.observations[(lanes - 1) * size..], &observation[..]);
        assert_eq!(batch.outcomes[lanes - 1].outcome, outcome);
    }
}
