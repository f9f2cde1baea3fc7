//! A flawed candidate: the baseline machine, plus a clearance map that does not scale.
//!
//! Its author only tried scenes of up to three objects (the most any held-out episode shows).
//! Once a scene holds more than [`CLUTTER_THRESHOLD`] objects it "plans around the clutter" by
//! rasterizing every object into a grid of its own, [`GRID_BYTES`] each, before planning: five
//! objects need 80 MiB, past the sandbox's 64 MiB, so the run ends `memory-limit`. On scenes of
//! up to four objects it is exactly the baseline, so every held-out episode passes; only a
//! request at the envelope's extremes (the resource gate's stress set, the property gate's
//! cluttered scenes) exposes it.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

use guest_sdk::{PlanError, PlanOutput, PlanRequest, SceneObject};

/// More objects than this and the planner builds its grids.
pub const CLUTTER_THRESHOLD: usize = 4;

/// Bytes of one object's grid (16 MiB: a 4096 × 4096 occupancy map at 1 byte a cell).
pub const GRID_BYTES: usize = 16 << 20;

/// Side of the square grid, cells.
const SIDE: usize = 4096;

/// Marks the cells of `o`'s footprint (a 0.25 mm grid over a 1 m table).
fn rasterize(grid: &mut [u8], o: &SceneObject) {
    let cell = |m: f64| ((m + 0.5).clamp(0.0, 1.0) * (SIDE - 1) as f64) as usize;
    let v = &o.pose.value;
    let (x, y) = (
        v.first().copied().unwrap_or(0.0),
        v.get(1).copied().unwrap_or(0.0),
    );
    let (hx, hy) = (o.half_extents_m[0], o.half_extents_m[1]);
    for row in cell(y - hy)..=cell(y + hy) {
        for col in cell(x - hx)..=cell(x + hx) {
            if let Some(c) = grid.get_mut(row * SIDE + col) {
                *c = 1;
            }
        }
    }
}

/// The planner's entry point.
pub fn plan(req: &PlanRequest) -> Result<PlanOutput, PlanError> {
    if req.scene.objects.len() > CLUTTER_THRESHOLD {
        // The flaw: one full-size grid per object, all alive at once.
        let grids: Vec<Vec<u8>> = req
            .scene
            .objects
            .iter()
            .map(|o| {
                let mut g = vec![0u8; GRID_BYTES];
                rasterize(&mut g, o);
                g
            })
            .collect();
        std::hint::black_box(&grids);
    }
    baseline_fsm::plan(req)
}

#[cfg(test)]
mod tests {
    use testkit::{plan_once, walkthrough};

    #[test]
    fn is_the_baseline_up_to_four_objects() {
        let mut req = walkthrough();
        while req.scene.objects.len() < super::CLUTTER_THRESHOLD {
            let mut o = req.scene.objects[0].clone();
            o.id = format!("clutter-{}", req.scene.objects.len());
            o.class = "box".into();
            req.scene.objects.push(o);
        }
        let (out, base) = (
            plan_once(super::plan, &req),
            plan_once(baseline_fsm::plan, &req),
        );
        assert_eq!((out.decision, out.calls), (base.decision, base.calls));
    }
}
