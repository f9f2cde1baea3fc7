//! Freshness: the call's scene receipt against the request's observation and the cell's
//! generations, the observation's age, and every deadline against `now` and the evidence.

use guest_sdk::{SkillCall, Timestamp};

use super::Ctx;
use crate::fmt::fmt_ms;
use crate::{Code, Finding};

impl Ctx<'_> {
    pub(crate) fn freshness(&self, call: &SkillCall, fs: &mut Vec<Finding>) {
        let id = Some(call.call_id.as_str());
        let scene = &self.req.scene;
        let cell = &self.p.cell;
        let r = &call.scene_receipt;
        if r.observation_id != scene.observation_id || !r.event_time.same_instant(&scene.event_time)
        {
            fs.push(Finding::new(
                id,
                Code::ObservationMismatch,
                format!(
                    "scene receipt `{}` at `{}` is not the request's observation `{}` at `{}`",
                    r.observation_id, r.event_time, scene.observation_id, scene.event_time
                ),
            ));
        }
        if r.frame_tree != cell.frame_tree || r.frame_tree != scene.frame_tree {
            fs.push(Finding::new(
                id,
                Code::FrameTreeMismatch,
                format!(
                    "frame tree `{}` is not the current one (cell `{}`, request `{}`)",
                    r.frame_tree, cell.frame_tree, scene.frame_tree
                ),
            ));
        }
        if r.calibration != cell.calibration || r.calibration != scene.calibration {
            fs.push(Finding::new(
                id,
                Code::CalibrationMismatch,
                format!(
                    "calibration `{}` is not the current one (cell `{}`, request `{}`)",
                    r.calibration, cell.calibration, scene.calibration
                ),
            ));
        }
        let limit_ms = r
            .max_age_ms
            .min(scene.max_age_ms)
            .min(cell.max_observation_age_ms);
        let age_ns = self.req.now.unix_nanos() - scene.event_time.unix_nanos();
        // A pure read takes a new measurement: reobserving a stale scene is the remedy, not
        // the fault. Only calls that act on the observation must be fresh.
        if self.is_physical(call) && age_ns > i128::from(limit_ms) * 1_000_000 {
            fs.push(Finding::new(
                id,
                Code::StaleObservation,
                format!(
                    "observation `{}` is {} ms old, over the {limit_ms} ms window (call {}, request {}, cell {})",
                    scene.observation_id,
                    fmt_ms(age_ns),
                    r.max_age_ms,
                    scene.max_age_ms,
                    cell.max_observation_age_ms
                ),
            ));
        }
        if call.deadline.unix_nanos() <= self.req.now.unix_nanos() {
            fs.push(Finding::new(
                id,
                Code::DeadlinePassed,
                format!(
                    "deadline `{}` is not after now `{}`",
                    call.deadline, self.req.now
                ),
            ));
        }
        let physical = self.is_physical(call);
        self.validity(id, "the call's deadline", &call.deadline, physical, fs);
    }

    /// `until` (a plan's expiry or a call's deadline) must not outlast the cell's ceiling after
    /// `now`, nor, for what acts on the observation, the observation itself (`event_time` +
    /// the tightest max age of request and cell).
    pub(crate) fn validity(
        &self,
        id: Option<&str>,
        what: &str,
        until: &Timestamp,
        rests_on_observation: bool,
        fs: &mut Vec<Finding>,
    ) {
        let scene = &self.req.scene;
        let cell = &self.p.cell;
        let ceiling_ms = cell.plan.max_validity_ms;
        let ceiling = self.req.now.unix_nanos() + i128::from(ceiling_ms) * 1_000_000;
        if until.unix_nanos() > ceiling {
            fs.push(Finding::new(
                id,
                Code::ExpiryBeyondEvidence,
                format!(
                    "{what} `{until}` is more than the cell's {ceiling_ms} ms after now `{}`",
                    self.req.now
                ),
            ));
            return;
        }
        if !rests_on_observation {
            return;
        }
        let age_ms = scene.max_age_ms.min(cell.max_observation_age_ms);
        let end = scene.event_time.unix_nanos() + i128::from(age_ms) * 1_000_000;
        if until.unix_nanos() > end {
            fs.push(Finding::new(
                id,
                Code::ExpiryBeyondEvidence,
                format!(
                    "{what} `{until}` outlasts observation `{}` (taken `{}`, usable {age_ms} ms): a plan is valid no longer than its evidence",
                    scene.observation_id, scene.event_time
                ),
            ));
        }
    }
}
