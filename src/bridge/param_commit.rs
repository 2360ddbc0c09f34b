//! Group commit of parameter writes: the PARAM_SETs that arrive within [`COMMIT_WINDOW`] of
//! the last save are applied to a staged copy of the parameters and saved together, in one
//! fsynced atomic rewrite of the file. A set that finds the last save older than the window is
//! saved at once (no added latency for a single write); a flood of sets costs at most one
//! save per window instead of one each.
//!
//! The echo (PARAM_VALUE) is still the acknowledgement: it goes out only once the value is on
//! disk, so the echoes of a group wait for its commit (at most [`COMMIT_WINDOW`], well inside
//! MAVSDK's and QGroundControl's parameter timeouts). Until then the parameters in force, and
//! what PARAM_REQUEST_READ answers, are the committed ones. A save that fails refuses every
//! set of the group, each said to its sender, the committed values left in force.

use super::*;

/// Sets arriving within this time of the last save are saved together with it.
pub const COMMIT_WINDOW: Duration = Duration::from_millis(100);

/// One accepted set waiting for its commit.
pub(super) struct StagedSet {
    index: usize,
    name: String,
    value: f64,
    from: Origin,
    effect: Effect,
}

/// The sets of the group being gathered and the parameters they make.
pub(super) struct Pending {
    staged: ParamStore,
    sets: Vec<StagedSet>,
    due: Instant,
}

/// The group commit's state in the bridge.
#[derive(Default)]
pub(super) struct ParamCommit {
    pending: Option<Pending>,
    last_save: Option<Instant>,
    /// Saves done (rewrites of the parameter file), for the shutdown log.
    pub(super) saves: u64,
}

impl Bridge {
    /// The parameters the next set is checked against: the staged ones while a group is
    /// being gathered, else those in force.
    pub(super) fn staged_store(&mut self) -> &mut ParamStore {
        let now = Instant::now();
        let due = match self.params.last_save {
            Some(t) => (t + COMMIT_WINDOW).max(now),
            None => now,
        };
        let store = &self.store;
        &mut self
            .params
            .pending
            .get_or_insert_with(|| Pending {
                staged: store.clone(),
                sets: Vec::new(),
                due,
            })
            .staged
    }

    /// A set accepted by the staged parameters: committed now if its group is due, else with
    /// the group at the end of the window.
    pub(super) fn stage_set(
        &mut self,
        index: usize,
        name: String,
        value: f64,
        from: Origin,
        effect: Effect,
    ) {
        let Some(p) = self.params.pending.as_mut() else {
            return;
        };
        p.sets.push(StagedSet {
            index,
            name,
            value,
            from,
            effect,
        });
        self.commit_due_params();
    }

    /// Drops a staged group that holds no set (a set refused by the staged parameters).
    pub(super) fn unstage_empty(&mut self) {
        if self
            .params
            .pending
            .as_ref()
            .is_some_and(|p| p.sets.is_empty())
        {
            self.params.pending = None;
        }
    }

    /// Every tick (and after each set): the group whose window is over is committed.
    pub(super) fn commit_due_params(&mut self) {
        if self
            .params
            .pending
            .as_ref()
            .is_some_and(|p| Instant::now() >= p.due)
        {
            self.commit_params();
        }
    }

    /// Saves the staged group (one rewrite) and, once on disk, puts it in force: the echoes,
    /// the change notifications, the effects (each once per group). A failed save refuses
    /// every set of the group.
    pub(super) fn commit_params(&mut self) {
        let Some(Pending { staged, sets, .. }) = self.params.pending.take() else {
            return;
        };
        if sets.is_empty() {
            return;
        }
        if let Some(path) = self.cfg.params_path.clone() {
            let saved = staged.save(&path, SYSTEM_ID, COMPONENT_ID);
            self.params.last_save = Some(Instant::now());
            self.params.saves += 1;
            if let Err(e) = saved {
                tracing::error!(path = %path.display(), error = %e, sets = sets.len(), "could not save the parameters");
                for s in &sets {
                    self.send_param(s.index, Some(s.from.peer));
                    self.text_to(
                        s.from.peer,
                        Severity::Warning,
                        &format!(
                            "param refused: {} not set: saving to {} failed: {e}",
                            s.name,
                            path.display()
                        ),
                    );
                }
                return;
            }
        }
        self.store = staged;
        let at = Instant::now() + Duration::from_millis(100);
        let mut effects: Vec<(Effect, String)> = Vec::new();
        for s in &sets {
            tracing::info!(name = %s.name, value = s.value, "parameter set");
            self.send_param(s.index, None);
            self.announce.push((at, s.index));
            let key = (s.effect, s.name.clone());
            let same = |(e, n): &(Effect, String)| {
                *e == s.effect && (s.effect != Effect::Restart || *n == s.name)
            };
            if !effects.iter().any(same) {
                effects.push(key);
            }
        }
        self.announce.dedup();
        self.auth.policy = self.store.model().link;
        for (effect, name) in effects {
            self.apply(effect, &name);
        }
    }
}
