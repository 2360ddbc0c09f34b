//! Test helpers shared by the supervisor's unit tests (commander and navigator): a vehicle
//! that tracks its reference perfectly, a hover to start from, and readers of the events.

pub(crate) use super::commander::ArmContext;
pub(crate) use super::failsafe::FailsafeSettings;
pub(crate) use super::geofence::{Geofence, Zone};
pub(crate) use super::navigator::plan::wp;
pub(crate) use super::supervisor::{Guidance, SensorState, Supervisor, VehicleSettings};
pub(crate) use super::{
    AttitudeTarget, Command, Event, Failsafe, FlightMode, MissionState, OrbitRequest, Reply,
    Setpoint, Severity,
};
pub(crate) use crate::ftc::{HealthDecision, HealthStatus};
pub(crate) use octoftc_hal::MOTORS;
pub(crate) use octoftc_mission::DEFAULT_ACCEPTANCE_RADIUS_M;

pub(crate) fn ctx() -> ArmContext {
    ArmContext {
        position_ok: true,
        crashed: false,
        settling: false,
        health: None,
        failed_motors: 0,
        tilt_rad: 0.0,
        imu_ok: true,
        esc_stale: [false; MOTORS],
    }
}

/// Flies the supervisor with a vehicle that tracks its reference perfectly.
pub(crate) fn fly(s: &mut Supervisor, from_s: f64, to_s: f64, pos: &mut [f64; 3]) -> Vec<Event> {
    let dt = 0.01;
    let mut events = Vec::new();
    let n = ((to_s - from_s) / dt).round() as usize;
    let mut vel = [0.0; 3];
    for k in 1..=n {
        let g = s.update(from_s + k as f64 * dt, dt, *pos, vel);
        if g.active {
            *pos = g.reference.position;
            vel = g.reference.velocity;
        }
        events.extend(s.drain_events());
    }
    events
}

pub(crate) fn health_without(motors: &[usize]) -> HealthStatus {
    use crate::allocation::{Allocator, Vector8};
    use crate::ftc::HealthAssessor;
    let a = octoftc_hal::Airframe::paper();
    let assessor = HealthAssessor::new(&a, Allocator::new(&a, Default::default()));
    let mut e = Vector8::repeat(1.0);
    for m in motors {
        e[m - 1] = 0.0;
    }
    assessor.assess(&e)
}

pub(crate) fn hovering() -> (Supervisor, [f64; 3]) {
    let mut s = Supervisor::new(VehicleSettings::default());
    let mut pos = [0.0; 3];
    s.update(0.0, 0.01, pos, [0.0; 3]);
    s.handle(Command::Arm { force: false }, &ctx());
    s.handle(Command::Takeoff { altitude_m: None }, &ctx());
    fly(&mut s, 0.0, 12.0, &mut pos);
    (s, pos)
}

/// The texts among `events` that contain `needle`.
pub(crate) fn said(events: &[Event], needle: &str) -> Vec<String> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Text(_, t) if t.contains(needle) => Some(t.clone()),
            _ => None,
        })
        .collect()
}

/// Flies like [`fly`], noting when each text was said (vehicle time, s).
pub(crate) fn fly_timed(
    s: &mut Supervisor,
    from_s: f64,
    to_s: f64,
    pos: &mut [f64; 3],
) -> Vec<(f64, Severity, String)> {
    let dt = 0.01;
    let mut texts = Vec::new();
    let n = ((to_s - from_s) / dt).round() as usize;
    let mut vel = [0.0; 3];
    for k in 1..=n {
        let t = from_s + k as f64 * dt;
        let g = s.update(t, dt, *pos, vel);
        if g.active {
            *pos = g.reference.position;
            vel = g.reference.velocity;
        }
        for e in s.drain_events() {
            if let Event::Text(sev, text) = e {
                texts.push((t, sev, text));
            }
        }
    }
    texts
}

/// Streams `a` every step from `from_s` for `seconds` to a vehicle that tracks the
/// altitude perfectly and holds x/y; returns the last guidance and the events.
pub(crate) fn fly_attitude(
    s: &mut Supervisor,
    a: AttitudeTarget,
    from_s: f64,
    seconds: f64,
    pos: &mut [f64; 3],
) -> (Guidance, Vec<Event>) {
    let dt = 0.01;
    let mut events = Vec::new();
    let mut last = None;
    for k in 1..=(seconds / dt).round() as usize {
        s.handle(Command::AttitudeTarget(a), &ctx());
        let g = s.update(from_s + k as f64 * dt, dt, *pos, [0.0; 3]);
        pos[2] = g.reference.position[2];
        events.extend(s.drain_events());
        last = Some(g);
    }
    (last.unwrap(), events)
}

pub(crate) fn with_failsafes(f: impl FnOnce(&mut FailsafeSettings)) -> VehicleSettings {
    let mut v = VehicleSettings::default();
    f(&mut v.failsafes);
    v
}

/// Armed and hovering at 1 m at t = 12 s with these settings.
pub(crate) fn hovering_with(settings: VehicleSettings) -> (Supervisor, [f64; 3]) {
    let (mut s, pos) = hovering();
    s.handle(Command::SetSettings(Box::new(settings)), &ctx());
    (s, pos)
}

pub(crate) fn matching<'a>(
    texts: &'a [(f64, Severity, String)],
    needle: &str,
) -> Vec<&'a (f64, Severity, String)> {
    texts
        .iter()
        .filter(|(_, _, t)| t.contains(needle))
        .collect()
}

pub(crate) fn reached_of(events: &[Event]) -> Vec<usize> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::ItemReached(i) => Some(*i),
            _ => None,
        })
        .collect()
}

pub(crate) fn square_fence(half_m: f64) -> Geofence {
    Geofence {
        zones: vec![Zone::Polygon {
            inclusion: true,
            vertices: vec![
                [-half_m, -half_m],
                [half_m, -half_m],
                [half_m, half_m],
                [-half_m, half_m],
            ],
        }],
    }
}

pub(crate) fn near(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
}
