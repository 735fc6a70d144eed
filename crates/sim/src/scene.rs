//! Scene changes that follow the job: the operator puts a body down (the TurtleBot
//! beside place 2) some time after a task of the job starts.
//!
//! A [`ScenePlan`] is told which task the decision layer is on and the simulated time
//! ([`ScenePlan::observe`]), and says which placements are due ([`ScenePlan::due`]).
//! The simulated robot applies them to its plant; the experiment's conductor, which
//! knows the decision state directly, uses the same plan.

/// One scene change.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenePlacement {
    /// The task (0-based) whose start triggers it.
    pub when_task_starts: usize,
    /// Simulated seconds after the trigger.
    pub delay_s: f64,
    /// The mocap body.
    pub body: String,
    /// Its new position, world frame, m.
    pub position_m: [f64; 3],
    /// Its new orientation, w x y z.
    pub quaternion_wxyz: [f64; 4],
}

/// The placements of a run and how far they are.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScenePlan {
    placements: Vec<ScenePlacement>,
    triggered: Vec<Option<f64>>,
    placed: Vec<bool>,
}

impl ScenePlan {
    /// A plan of these placements, none triggered.
    pub fn new(placements: Vec<ScenePlacement>) -> ScenePlan {
        let n = placements.len();
        ScenePlan { placements, triggered: vec![None; n], placed: vec![false; n] }
    }

    /// The decision layer is on job task `task_index` (0-based; `None`: none) at `t_s`.
    pub fn observe(&mut self, task_index: Option<usize>, t_s: f64) {
        for (k, p) in self.placements.iter().enumerate() {
            if self.triggered[k].is_none() && task_index.is_some_and(|i| i >= p.when_task_starts) {
                self.triggered[k] = Some(t_s + p.delay_s);
            }
        }
    }

    /// The placements due at `t_s` that were not applied yet; each is returned once.
    pub fn due(&mut self, t_s: f64) -> Vec<&ScenePlacement> {
        let mut out = Vec::new();
        for (k, p) in self.placements.iter().enumerate() {
            if !self.placed[k] && self.triggered[k].is_some_and(|at| t_s >= at) {
                self.placed[k] = true;
                out.push(p);
            }
        }
        out
    }

    /// Whether there is nothing left to place.
    pub fn is_done(&self) -> bool {
        self.placed.iter().all(|p| *p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_placement_is_due_its_delay_after_its_task_starts_and_only_once() {
        let p = ScenePlacement {
            when_task_starts: 1,
            delay_s: 1.5,
            body: "turtlebot".into(),
            position_m: [0.0; 3],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        };
        let mut plan = ScenePlan::new(vec![p]);
        plan.observe(Some(0), 1.0);
        assert!(plan.due(10.0).is_empty());
        plan.observe(Some(1), 2.0);
        plan.observe(Some(1), 3.0);
        assert!(plan.due(3.4).is_empty());
        assert_eq!(plan.due(3.5).len(), 1);
        assert!(plan.due(4.0).is_empty());
        assert!(plan.is_done());
    }
}
