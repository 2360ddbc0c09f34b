//! [`MissionFollower`]: flies a [`MissionPlan`] item by item, producing a [`Reference`] at any
//! rate.
//!
//! Each call of [`MissionFollower::update`] first advances the active segment to the call's time
//! (with the measured velocity), then lets the current item finish and the next ones start as
//! far as they can at that time (items that take no time, such as `ChangeSpeed` or a `HoldUntil`
//! already passed, complete in the same call), and returns the reference of whatever segment is
//! active. Segments start on the generator's step grid (`k * step_s`), so the reference does not
//! depend on the call rate. A segment counts as flown once its reference is on the goal and at
//! rest ([`SegmentGenerator::at_rest`], a few steps after it reached the goal), so the next
//! segment starts from zero speed without a jump. After the last item the reference holds where
//! it is.
//!
//! Robustness: `update` never panics. A non-finite time changes nothing and returns the last
//! reference; a non-finite measured position never satisfies an acceptance test (the item
//! waits, holding its reference); a non-finite measured velocity counts as zero in the
//! generator; time going backwards just holds.

use serde::Serialize;

use crate::limits::{check_speed, Climb};
use crate::trajectory::distance;
use crate::{
    MissionError, MissionItem, MissionPlan, Reference, SegmentGenerator, TrajectoryLimits,
};

/// Acceptance radius of items that have none of their own (`Takeoff`, the horizontal leg of
/// `ReturnToLaunch`), m.
pub const DEFAULT_ACCEPTANCE_RADIUS_M: f64 = 0.2;

/// A `Land` (or the descent of `ReturnToLaunch`) has landed once its reference is on the ground
/// and the measured altitude is at most this, m.
pub const LANDED_ALTITUDE_M: f64 = 0.1;

/// Slack when comparing the mission clock with a hold's end, s, so that a time stamp a rounding
/// error short of it still counts (keeps the result independent of the call rate).
const TIME_SLACK_S: f64 = 1e-9;

/// Item `index` of the plan was reached (completed, for items without a place) at `time_s`;
/// what a bridge turns into MISSION_ITEM_REACHED.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ItemReached {
    pub index: usize,
    pub time_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// The current item has not started.
    Start,
    /// Flying the item's segment; `leg` 1 is the descent of `ReturnToLaunch`.
    Moving { leg: u8 },
    /// Holding until the time (after a waypoint was reached, or during a delay).
    Holding { until_s: f64 },
}

/// Flies a [`MissionPlan`].
#[derive(Debug, Clone)]
pub struct MissionFollower {
    plan: MissionPlan,
    limits: TrajectoryLimits,
    launch: [f64; 3],
    index: usize,
    phase: Phase,
    segment: Option<SegmentGenerator>,
    /// What the active segment is flown for (its speeds: see [`Climb`]).
    climb: Climb,
    /// Reference position when no segment has been flown yet.
    hold: [f64; 3],
    reached: Vec<ItemReached>,
    landed: bool,
    last: Reference,
    /// Jumps taken so far, per item (non-zero only at `Jump` items).
    jumps: Vec<u16>,
    /// (a, b): when the index reaches a, go on at b (once): the items before a were a prefix.
    resume: Option<(usize, usize)>,
    /// Stop (finished) at a `ReturnToLaunch` item instead of flying it.
    stop_at_return: bool,
    stopped: bool,
}

impl MissionFollower {
    /// A follower of `plan` for a vehicle that launched from `launch_position` (earth frame, m),
    /// where the reference starts and where `ReturnToLaunch` returns. Non-finite coordinates of
    /// the launch position are taken as 0.
    pub fn new(plan: MissionPlan, launch_position: [f64; 3]) -> Self {
        let launch = launch_position.map(|c| if c.is_finite() { c } else { 0.0 });
        let n = plan.len();
        Self {
            limits: plan.limits(),
            plan,
            launch,
            index: 0,
            phase: Phase::Start,
            segment: None,
            climb: Climb::Other,
            hold: launch,
            reached: Vec::new(),
            landed: false,
            last: Reference::hold(launch),
            jumps: vec![0; n],
            resume: None,
            stop_at_return: false,
            stopped: false,
        }
    }

    /// A follower that flies the first `prefix` items of `plan`, then goes on at item `start`
    /// (at once when `prefix` is 0); for a mission resumed at an item, with an automatic
    /// takeoff put before it. A `start` past the end finishes the plan.
    pub fn resuming(
        plan: MissionPlan,
        launch_position: [f64; 3],
        prefix: usize,
        start: usize,
    ) -> Self {
        let mut f = Self::new(plan, launch_position);
        if prefix == 0 {
            f.index = start;
        } else if start != prefix {
            f.resume = Some((prefix, start));
        }
        f
    }

    /// Makes the plan end at its first `ReturnToLaunch` reached (not flown): the caller flies
    /// the return its own way (to a rally point, say).
    pub fn stop_at_return(mut self) -> Self {
        self.stop_at_return = true;
        self
    }

    /// Carries jump counts over from an earlier follower of the same plan (PX4 keeps them
    /// until the mission is reset, so a paused and resumed loop does not start counting anew).
    /// Counts of another length are ignored.
    pub fn with_jump_counts(mut self, counts: &[u16]) -> Self {
        if counts.len() == self.jumps.len() {
            self.jumps.copy_from_slice(counts);
        }
        self
    }

    /// How often each item's jump was taken (0 for other items).
    pub fn jump_counts(&self) -> &[u16] {
        &self.jumps
    }

    /// Index of the item the plan stopped at, or its length once all items are done.
    pub fn end_index(&self) -> usize {
        self.index.min(self.plan.len())
    }

    /// Advances the mission to time `t_s` (s, the mission clock) given the vehicle's measured
    /// position (m) and velocity (m/s), earth frame, and returns the reference to track.
    pub fn update(
        &mut self,
        t_s: f64,
        measured_position: [f64; 3],
        measured_velocity: [f64; 3],
    ) -> Reference {
        if !t_s.is_finite() {
            return self.last;
        }
        if let Some(seg) = self.segment.as_mut() {
            seg.advance_to(t_s, measured_velocity);
        }
        // Every item needs at most three transitions (start, reach, end of hold).
        let mut budget = 3 * self.plan.len() + 3;
        while budget > 0 && self.progress(t_s, measured_position) {
            budget -= 1;
        }
        self.last = self.reference_now();
        self.last
    }

    /// One transition of the current item, if its condition holds at `t`; false if it waits.
    fn progress(&mut self, t: f64, pos: [f64; 3]) -> bool {
        let Some(&item) = self.plan.items().get(self.index) else {
            return false;
        };
        match item {
            MissionItem::Takeoff { altitude_m } => self.progress_takeoff(altitude_m, t, pos),
            MissionItem::Waypoint {
                position_m,
                hold_s,
                acceptance_radius_m,
                ..
            } => self.progress_waypoint(position_m, hold_s, acceptance_radius_m, t, pos),
            MissionItem::ChangeSpeed { speed_m_s } => {
                // Validated by the plan; re-checked so a bad value can never reach a generator.
                if check_speed(speed_m_s).is_ok() {
                    self.limits.max_speed_m_s = speed_m_s;
                }
                self.complete(t);
                true
            }
            MissionItem::Delay { seconds } => self.progress_delay(seconds, t),
            MissionItem::HoldUntil { time_s } => self.complete_if(t + TIME_SLACK_S >= time_s, t),
            MissionItem::Land => self.progress_land(t, pos),
            MissionItem::ReturnToLaunch => self.progress_return(t, pos),
            MissionItem::Skip => {
                self.complete(t);
                true
            }
            MissionItem::Jump { target, repeat } => {
                self.jump(target, repeat);
                true
            }
        }
    }

    /// Completes the current item at `t` if `done`; whether it did.
    fn complete_if(&mut self, done: bool, t: f64) -> bool {
        if done {
            self.complete(t);
        }
        done
    }

    /// Moves on past a phase the item cannot be in (e.g. a Takeoff holding) rather than stall.
    fn skip_impossible_phase(&mut self) -> bool {
        self.next();
        true
    }

    /// A `Takeoff`: climbs straight up to `altitude_m`, done once there.
    fn progress_takeoff(&mut self, altitude_m: f64, t: f64, pos: [f64; 3]) -> bool {
        match self.phase {
            Phase::Start => {
                let p = self.reference_now().position;
                self.start_segment_for([p[0], p[1], altitude_m], t, Climb::Takeoff);
                true
            }
            Phase::Moving { .. } => {
                self.complete_if(self.segment_reached(pos, DEFAULT_ACCEPTANCE_RADIUS_M), t)
            }
            Phase::Holding { .. } => self.skip_impossible_phase(),
        }
    }

    /// A `Waypoint`: flies to `position_m`, is reached once accepted there, then holds `hold_s`.
    fn progress_waypoint(
        &mut self,
        position_m: [f64; 3],
        hold_s: f64,
        acceptance_radius_m: f64,
        t: f64,
        pos: [f64; 3],
    ) -> bool {
        match self.phase {
            Phase::Start => {
                self.start_segment(position_m, t);
                true
            }
            Phase::Moving { .. } => {
                if self.segment_reached(pos, acceptance_radius_m) {
                    self.reached.push(ItemReached {
                        index: self.index,
                        time_s: t,
                    });
                    self.phase = Phase::Holding {
                        until_s: t + hold_s,
                    };
                    true
                } else {
                    false
                }
            }
            Phase::Holding { until_s } => {
                if t + TIME_SLACK_S >= until_s {
                    self.next();
                    true
                } else {
                    false
                }
            }
        }
    }

    /// A `Delay`: holds for `seconds`, done when the time is up.
    fn progress_delay(&mut self, seconds: f64, t: f64) -> bool {
        match self.phase {
            Phase::Start => {
                self.phase = Phase::Holding {
                    until_s: t + seconds,
                };
                true
            }
            Phase::Holding { until_s } => self.complete_if(t + TIME_SLACK_S >= until_s, t),
            Phase::Moving { .. } => self.skip_impossible_phase(),
        }
    }

    /// A `Land`: descends straight down, done once landed.
    fn progress_land(&mut self, t: f64, pos: [f64; 3]) -> bool {
        match self.phase {
            Phase::Start => {
                let p = self.reference_now().position;
                self.start_segment_for([p[0], p[1], 0.0], t, Climb::Land);
                true
            }
            Phase::Moving { .. } => self.complete_if_landed(t, pos),
            Phase::Holding { .. } => self.skip_impossible_phase(),
        }
    }

    /// A `ReturnToLaunch`: flies level to above the launch point (leg 0), then descends (leg 1),
    /// done once landed; or stops the plan here if it was made to.
    fn progress_return(&mut self, t: f64, pos: [f64; 3]) -> bool {
        match self.phase {
            Phase::Start if self.stop_at_return => {
                self.stopped = true;
                false
            }
            Phase::Start => {
                let p = self.reference_now().position;
                self.start_segment([self.launch[0], self.launch[1], p[2]], t);
                true
            }
            Phase::Moving { leg: 1 } => self.complete_if_landed(t, pos),
            Phase::Moving { .. } => {
                if self.segment_reached(pos, DEFAULT_ACCEPTANCE_RADIUS_M) {
                    let p = self.reference_now().position;
                    self.start_segment_for([p[0], p[1], 0.0], t, Climb::Land);
                    self.phase = Phase::Moving { leg: 1 };
                    true
                } else {
                    false
                }
            }
            Phase::Holding { .. } => self.skip_impossible_phase(),
        }
    }

    /// The descent of a `Land` or `ReturnToLaunch`: completes the item once it has landed.
    fn complete_if_landed(&mut self, t: f64, pos: [f64; 3]) -> bool {
        if self.segment_landed(pos) {
            self.landed = true;
            self.complete(t);
            true
        } else {
            false
        }
    }

    /// A `Jump` to `target`: taken while the item's count is below `repeat`, then passed.
    fn jump(&mut self, target: usize, repeat: u16) {
        // PX4: jump while the item's count is below its repeat count, then go past it.
        let count = self.jumps.get(self.index).copied().unwrap_or(u16::MAX);
        if count < repeat && target < self.plan.len() {
            if let Some(c) = self.jumps.get_mut(self.index) {
                *c += 1;
            }
            self.index = target;
            self.phase = Phase::Start;
        } else {
            self.next();
        }
    }

    /// Starts a segment from the current reference to `goal`, on the step grid at or before `t`,
    /// and enters the moving phase. Any motion clears `landed`.
    fn start_segment(&mut self, goal: [f64; 3], t: f64) {
        self.start_segment_for(goal, t, Climb::Other);
    }

    /// A segment to `goal` at the speeds of `climb` (a takeoff's, a landing's, or the climb and
    /// sink speeds; the same for the paper's limits). A landing with a slowdown slows near the
    /// ground it lands on (the goal's altitude).
    fn start_segment_for(&mut self, goal: [f64; 3], t: f64, climb: Climb) {
        let start = self.reference_now().position;
        let dt = self.limits.step_s;
        let t0 = (t / dt + 1e-6).floor() * dt;
        let t0 = if t0.is_finite() { t0 } else { t };
        let limits = self.limits.along(start, goal, climb);
        let mut seg = SegmentGenerator::new_unchecked(start, goal, limits, t0);
        if let Some((slow, land)) = self.land_slowdown(climb) {
            seg = seg.with_slowdown(slow, land);
        }
        seg.advance_to(t, [0.0; 3]);
        self.segment = Some(seg);
        self.climb = climb;
        self.phase = Phase::Moving { leg: 0 };
        self.landed = false;
    }

    /// A landing's slowdown and landing speed, where the limits have them.
    fn land_slowdown(&self, climb: Climb) -> Option<(crate::LandSlowdown, f64)> {
        let v = self.limits.vertical.filter(|_| climb == Climb::Land)?;
        v.land_slowdown.map(|s| (s, v.land_m_s))
    }

    fn segment_reached(&self, pos: [f64; 3], radius: f64) -> bool {
        self.segment
            .as_ref()
            .is_some_and(|s| s.at_rest() && distance(pos, s.goal()) <= radius)
    }

    fn segment_landed(&self, pos: [f64; 3]) -> bool {
        self.segment
            .as_ref()
            .is_some_and(|s| s.at_rest() && pos[2] <= LANDED_ALTITUDE_M)
    }

    /// Records the current item as reached at `t` and moves to the next.
    fn complete(&mut self, t: f64) {
        self.reached.push(ItemReached {
            index: self.index,
            time_s: t,
        });
        self.next();
    }

    fn next(&mut self) {
        self.index += 1;
        if let Some((at, go_on)) = self.resume {
            if self.index == at {
                self.index = go_on;
                self.resume = None;
            }
        }
        self.phase = Phase::Start;
    }

    fn reference_now(&self) -> Reference {
        self.segment
            .as_ref()
            .map_or(Reference::hold(self.hold), SegmentGenerator::reference)
    }

    /// Changes the cruise speed at once, for the active segment too (an immediate
    /// DO_CHANGE_SPEED command; as a mission item use [`MissionItem::ChangeSpeed`]). Refuses
    /// speeds outside (0, 20] m/s. With separate vertical speeds it is the horizontal speed:
    /// the active segment keeps its vertical limit (a landing is not sped up to a cruise speed).
    pub fn set_max_speed(&mut self, speed_m_s: f64) -> Result<(), MissionError> {
        check_speed(speed_m_s).map_err(|reason| MissionError::InvalidLimit {
            field: "speed_m_s".to_string(),
            reason,
        })?;
        self.limits.max_speed_m_s = speed_m_s;
        let limits = self.limits;
        let climb = self.climb;
        if let Some(seg) = self.segment.as_mut() {
            let along = limits.along(seg.start(), seg.goal(), climb).max_speed_m_s;
            seg.set_max_speed(along)?;
        }
        Ok(())
    }

    /// Index of the item being flown; `None` once the plan is finished.
    pub fn current_item(&self) -> Option<usize> {
        (self.index < self.plan.len() && !self.stopped).then_some(self.index)
    }

    /// Every item reached so far, in order, with the time it was reached. A waypoint is reached
    /// when the vehicle is accepted at it (before its hold); `Delay` and `HoldUntil` when their
    /// time is up; `ChangeSpeed` at once; `Takeoff`, `Land` and `ReturnToLaunch` when done.
    pub fn reached(&self) -> &[ItemReached] {
        &self.reached
    }

    /// All items done (the reference then holds).
    pub fn is_finished(&self) -> bool {
        self.index >= self.plan.len() || self.stopped
    }

    /// A `Land` or `ReturnToLaunch` has landed and nothing has moved the vehicle since. False at
    /// the start, even if the vehicle sits on the ground.
    pub fn landed(&self) -> bool {
        self.landed
    }

    /// The reference returned by the last [`MissionFollower::update`] (the launch position
    /// before the first).
    pub fn reference(&self) -> Reference {
        self.last
    }

    /// The current limits (the plan's, with any speed change applied).
    pub fn limits(&self) -> TrajectoryLimits {
        self.limits
    }

    pub fn plan(&self) -> &MissionPlan {
        &self.plan
    }

    pub fn launch_position(&self) -> [f64; 3] {
        self.launch
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::norm;

    /// Runs `follower` at `rate_hz` up to `end_s` with a vehicle that is exactly where the last
    /// reference was, moving at its velocity; returns (time, reference) per call.
    pub(crate) fn fly_perfectly(
        follower: &mut MissionFollower,
        rate_hz: u32,
        end_s: f64,
    ) -> Vec<(f64, Reference)> {
        let mut r = follower.reference();
        let n = (end_s * f64::from(rate_hz)).round() as u32;
        (1..=n)
            .map(|i| {
                let t = f64::from(i) / f64::from(rate_hz);
                r = follower.update(t, r.position, r.velocity);
                (t, r)
            })
            .collect()
    }

    fn plan(items: Vec<MissionItem>) -> MissionPlan {
        MissionPlan::new(items, TrajectoryLimits::default()).unwrap()
    }

    fn wp(position_m: [f64; 3], hold_s: f64) -> MissionItem {
        MissionItem::Waypoint {
            position_m,
            hold_s,
            acceptance_radius_m: 0.2,
            yaw_rad: None,
        }
    }

    #[test]
    fn a_jump_repeats_its_loop_repeat_times_then_goes_on_and_skips_are_done_at_once() {
        let items = vec![
            MissionItem::Takeoff { altitude_m: 1.0 },
            wp([1.0, 0.0, 1.0], 0.0),
            MissionItem::Skip,
            wp([0.0, 0.0, 1.0], 0.0),
            MissionItem::Jump {
                target: 1,
                repeat: 2,
            },
            MissionItem::Skip,
        ];
        let mut f = MissionFollower::new(plan(items), [0.0; 3]);
        fly_perfectly(&mut f, 100, 120.0);
        assert!(f.is_finished());
        let idx: Vec<usize> = f.reached().iter().map(|e| e.index).collect();
        // The loop 1..=3 three times (once, then two jumps), then the last skip.
        assert_eq!(idx, [0, 1, 2, 3, 1, 2, 3, 1, 2, 3, 5]);
        assert_eq!(f.jump_counts()[4], 2);
        // Counts carried into a new follower: the loop is not flown again.
        let items = f.plan().clone();
        let mut g = MissionFollower::resuming(items, [0.0, 0.0, 1.0], 0, 4)
            .with_jump_counts(f.jump_counts());
        fly_perfectly(&mut g, 100, 1.0);
        let idx: Vec<usize> = g.reached().iter().map(|e| e.index).collect();
        assert_eq!(idx, [5]);
    }

    #[test]
    fn a_prefix_is_flown_before_the_resumed_item_and_a_return_can_stop_the_plan() {
        let items = vec![
            MissionItem::Takeoff { altitude_m: 1.0 },
            wp([1.0, 0.0, 1.0], 0.0),
            wp([2.0, 0.0, 1.0], 0.0),
            MissionItem::ReturnToLaunch,
            wp([3.0, 0.0, 1.0], 0.0),
        ];
        let mut f = MissionFollower::resuming(plan(items), [0.0; 3], 1, 2).stop_at_return();
        fly_perfectly(&mut f, 100, 60.0);
        let idx: Vec<usize> = f.reached().iter().map(|e| e.index).collect();
        assert_eq!(idx, [0, 2]);
        assert!(f.is_finished());
        assert_eq!(f.current_item(), None);
        assert_eq!(f.end_index(), 3);
        assert_eq!(f.reference().position, [2.0, 0.0, 1.0]);
    }

    #[test]
    fn land_ends_with_landed() {
        let mut f = MissionFollower::new(
            plan(vec![
                MissionItem::Takeoff { altitude_m: 1.0 },
                MissionItem::Land,
            ]),
            [0.3, -0.2, 0.0],
        );
        let run = fly_perfectly(&mut f, 100, 20.0);
        assert!(f.landed());
        assert!(f.is_finished());
        assert_eq!(f.current_item(), None);
        assert_eq!(run.last().unwrap().1.position, [0.3, -0.2, 0.0]);
        let peak = run.iter().map(|(_, r)| r.position[2]).fold(0.0, f64::max);
        assert_eq!(peak, 1.0);
        let idx: Vec<usize> = f.reached().iter().map(|e| e.index).collect();
        assert_eq!(idx, [0, 1]);
    }

    #[test]
    fn landed_needs_the_vehicle_on_the_ground() {
        let mut f = MissionFollower::new(plan(vec![MissionItem::Land]), [0.0, 0.0, 1.0]);
        for i in 1..=2000 {
            // The vehicle does not descend.
            f.update(f64::from(i) * 0.01, [0.0, 0.0, 1.0], [0.0; 3]);
        }
        assert!(!f.landed());
        assert_eq!(f.current_item(), Some(0));
        assert_eq!(f.reference().position, [0.0, 0.0, 0.0]);
        f.update(20.01, [0.0, 0.0, 0.05], [0.0; 3]);
        assert!(f.landed());
    }

    #[test]
    fn change_speed_changes_the_cruise_speed() {
        let top_speed = |items: Vec<MissionItem>| {
            let mut f = MissionFollower::new(plan(items), [0.0; 3]);
            let run = fly_perfectly(&mut f, 100, 60.0);
            assert!(f.is_finished());
            run.iter().map(|(_, r)| r.speed()).fold(0.0, f64::max)
        };
        let leg = wp([10.0, 0.0, 1.0], 0.0);
        let takeoff = MissionItem::Takeoff { altitude_m: 1.0 };
        let normal = top_speed(vec![takeoff, leg]);
        let faster = top_speed(vec![
            takeoff,
            MissionItem::ChangeSpeed { speed_m_s: 0.5 },
            leg,
        ]);
        assert!((normal - 0.3).abs() < 1e-12, "{normal}");
        assert!((faster - 0.5).abs() < 1e-12, "{faster}");
    }

    #[test]
    fn set_max_speed_applies_to_the_active_segment() {
        let mut f = MissionFollower::new(plan(vec![wp([20.0, 0.0, 0.0], 0.0)]), [0.0; 3]);
        let mut r = f.reference();
        for i in 1..=1000 {
            r = f.update(f64::from(i) * 0.01, r.position, r.velocity);
        }
        f.set_max_speed(0.1).unwrap();
        for i in 1001..=2000 {
            r = f.update(f64::from(i) * 0.01, r.position, r.velocity);
            assert!(norm(r.acceleration) <= 0.2 + 1e-9);
        }
        assert!((r.speed() - 0.1).abs() < 1e-12);
        assert!(f.set_max_speed(-1.0).is_err());
        assert_eq!(f.limits().max_speed_m_s, 0.1);
    }

    /// Guided flight's limits as PX4 flies them (1 m/s^2, 5 m/s across, 3 up, 1.5 down, 1.5
    /// takeoff, 0.7 landing) with PX4's slow landing.
    fn guided() -> TrajectoryLimits {
        TrajectoryLimits {
            max_accel_m_s2: 1.0,
            max_speed_m_s: 5.0,
            vertical: Some(crate::VerticalSpeeds {
                up_m_s: 3.0,
                down_m_s: 1.5,
                takeoff_m_s: 1.5,
                land_m_s: 0.7,
                land_slowdown: Some(crate::LandSlowdown::PX4),
            }),
            ..TrajectoryLimits::default()
        }
    }

    #[test]
    fn a_slow_landing_sinks_fast_above_alt1_slows_between_and_lands_at_the_landing_speed() {
        let limits = guided();
        let slow = limits.vertical.unwrap().land_slowdown.unwrap();
        let plan = MissionPlan::new(vec![MissionItem::Land], limits).unwrap();
        let mut f = MissionFollower::new(plan, [0.0, 0.0, 30.0]);
        let run = fly_perfectly(&mut f, 100, 60.0);
        assert!(f.landed());
        let mut fastest_low = 0.0_f64;
        for (t, r) in &run {
            let (z, sink) = (r.position[2], -r.velocity[2]);
            // Never faster than the slowdown allows at its height (the brake towards it is at
            // 1 m/s^2: a step's 0.01 m/s of slack).
            let cap = slow.speed_at(z, 1.5, 0.7);
            assert!(sink <= cap + 0.011, "t={t}: {sink} m/s at {z} m, cap {cap}");
            if z < slow.alt2_m {
                fastest_low = fastest_low.max(sink);
            }
        }
        let at = |h: f64| {
            run.iter()
                .find(|(_, r)| r.position[2] <= h)
                .map(|(_, r)| -r.velocity[2])
                .unwrap()
        };
        assert!((at(20.0) - 1.5).abs() < 1e-9, "{}", at(20.0));
        assert!((at(7.5) - 1.1).abs() < 0.02, "{}", at(7.5));
        assert!((at(3.0) - 0.7).abs() < 1e-9, "{}", at(3.0));
        assert!(fastest_low <= 0.7 + 0.011, "{fastest_low}");
        // 20 m at 1.5 (13.3 s), 5 m averaging 1.1 (4.5 s), 5 m at 0.7 (7.1 s), plus braking.
        let landed_at = f.reached()[0].time_s;
        assert!((24.0..28.0).contains(&landed_at), "{landed_at}");
    }

    #[test]
    fn a_speed_change_during_a_landing_keeps_its_vertical_limit() {
        let plan = MissionPlan::new(vec![MissionItem::Land], guided()).unwrap();
        let mut f = MissionFollower::new(plan, [0.0, 0.0, 30.0]);
        let mut r = f.reference();
        for i in 1..=500 {
            r = f.update(f64::from(i) * 0.01, r.position, r.velocity);
        }
        f.set_max_speed(8.0).unwrap();
        for i in 501..=1000 {
            r = f.update(f64::from(i) * 0.01, r.position, r.velocity);
            assert!(-r.velocity[2] <= 1.5 + 1e-9, "{r:?}");
        }
        assert_eq!(f.limits().max_speed_m_s, 8.0);
    }

    #[test]
    fn waypoint_waits_for_the_vehicle_then_holds() {
        let mut f = MissionFollower::new(
            plan(vec![
                wp([1.0, 0.0, 0.0], 2.0),
                MissionItem::Delay { seconds: 1.0 },
            ]),
            [0.0; 3],
        );
        // The vehicle stays at the launch point: the reference arrives, the item waits.
        for i in 1..=2000 {
            f.update(f64::from(i) * 0.01, [0.0; 3], [0.0; 3]);
        }
        assert_eq!(f.current_item(), Some(0));
        assert!(f.reached().is_empty());
        // Within the acceptance radius: reached at once, then held for 2 s, then the delay.
        f.update(20.01, [0.85, 0.0, 0.0], [0.0; 3]);
        assert_eq!(
            f.reached(),
            &[ItemReached {
                index: 0,
                time_s: 20.01
            }]
        );
        f.update(22.0, [1.0, 0.0, 0.0], [0.0; 3]);
        assert_eq!(f.current_item(), Some(0));
        f.update(22.02, [1.0, 0.0, 0.0], [0.0; 3]);
        assert_eq!(f.current_item(), Some(1));
        f.update(23.03, [1.0, 0.0, 0.0], [0.0; 3]);
        assert!(f.is_finished());
        assert_eq!(f.reached().len(), 2);
    }

    #[test]
    fn return_to_launch_flies_level_then_lands_at_launch() {
        let launch = [0.0, 0.0, 0.0];
        let mut f = MissionFollower::new(
            plan(vec![
                MissionItem::Takeoff { altitude_m: 1.5 },
                wp([1.0, 1.0, 1.5], 0.0),
                MissionItem::ReturnToLaunch,
            ]),
            launch,
        );
        let run = fly_perfectly(&mut f, 100, 40.0);
        assert!(f.landed() && f.is_finished());
        assert_eq!(run.last().unwrap().1.position, launch);
        // While coming back horizontally the altitude stays 1.5 m.
        for (_, r) in &run {
            let horizontal = r.position[0].hypot(r.position[1]);
            if horizontal > 1e-6 && r.position[0] < 1.0 - 1e-6 {
                assert_eq!(r.position[2], 1.5, "{r:?}");
            }
        }
    }

    #[test]
    fn reference_speed_is_continuous_through_waypoints_without_hold() {
        let mut f = MissionFollower::new(
            plan(vec![
                MissionItem::Takeoff { altitude_m: 1.0 },
                wp([1.0, 0.0, 1.0], 0.0),
                wp([1.0, 1.0, 1.0], 0.0),
                wp([0.0, 0.0, 0.5], 0.0),
            ]),
            [0.0; 3],
        );
        let run = fly_perfectly(&mut f, 100, 40.0);
        assert!(f.is_finished());
        for w in run.windows(2) {
            let dv = [0, 1, 2].map(|k| w[1].1.velocity[k] - w[0].1.velocity[k]);
            assert!(norm(dv) <= 0.2 * 0.01 + 1e-12, "t={}: {dv:?}", w[1].0);
        }
    }

    #[test]
    fn zero_time_items_complete_in_one_update() {
        let mut f = MissionFollower::new(
            plan(vec![
                MissionItem::ChangeSpeed { speed_m_s: 1.0 },
                MissionItem::HoldUntil { time_s: 0.5 },
                wp([0.0; 3], 0.0),
                MissionItem::Delay { seconds: 0.0 },
            ]),
            [0.0; 3],
        );
        f.update(0.4, [0.0; 3], [0.0; 3]);
        assert_eq!(f.current_item(), Some(1));
        f.update(0.5, [0.0; 3], [0.0; 3]);
        assert!(f.is_finished());
        let idx: Vec<usize> = f.reached().iter().map(|e| e.index).collect();
        assert_eq!(idx, [0, 1, 2, 3]);
    }

    #[test]
    fn empty_plan_holds_the_launch_position() {
        let mut f = MissionFollower::new(plan(vec![]), [1.0, 2.0, 0.0]);
        assert!(f.is_finished());
        assert_eq!(
            f.update(3.0, [0.0; 3], [0.0; 3]),
            Reference::hold([1.0, 2.0, 0.0])
        );
    }

    #[test]
    fn garbage_inputs_never_panic() {
        let mut f = MissionFollower::new(
            plan(vec![
                MissionItem::Takeoff { altitude_m: 1.0 },
                wp([1.0, 0.0, 1.0], 1.0),
                MissionItem::ReturnToLaunch,
            ]),
            [f64::NAN, f64::INFINITY, 0.0],
        );
        assert_eq!(f.launch_position(), [0.0; 3]);
        let weird = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -1e300,
            1e300,
            0.0,
            -0.0,
            f64::MAX,
            f64::MIN_POSITIVE,
        ];
        for (i, &t) in weird.iter().enumerate() {
            for &p in &weird {
                let r = f.update(t, [p, -p, p], [p, p, -p]);
                assert!(
                    r.position.iter().all(|c| c.is_finite()),
                    "t={t} p={p} ({i})"
                );
            }
        }
    }
}
