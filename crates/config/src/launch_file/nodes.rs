//! The typed configuration of each node core (crate `mpl-nodes`) that a launch file describes:
//! the one place where launch-file keys become node settings, for the service processes and
//! `mpl simulate` alike.

use mpl_flocking::HumanPreference;
use mpl_learner::online::OnlineAdapter;
use mpl_nodes::flocking::FlockingConfig;
use mpl_nodes::physics::Horizon;
use mpl_nodes::planner::PlannerConfig;
use mpl_nodes::schedule::PlanSchedule;
use mpl_physics::{FlawPreset, World, WorldConfig};

use super::{AgentModel, Loaded};

impl Loaded {
    /// The planner's schedule: period P and lead L in ticks.
    pub fn plan_schedule(&self) -> PlanSchedule {
        let f = &self.file;
        let tick_s = *f.run.tick_s.get_ref();
        PlanSchedule::new(f.planner.period_ticks(tick_s), f.planner.lead_ticks(tick_s))
    }

    /// The planner core's configuration.
    pub fn planner_config(&self) -> PlannerConfig {
        let p = &self.file.planner;
        PlannerConfig {
            schedule: self.plan_schedule(),
            cell: *p.cell_m.get_ref(),
            region_radius: *p.region_radius_m.get_ref(),
        }
    }

    /// The flocking core's configuration: the flaw preset's timing and ranges, the tick, the
    /// route (the launch file's waypoints, or the site's targets nearest first) and whether the
    /// plan's region faces become walls.
    pub fn flocking_config(&self) -> FlockingConfig {
        let f = &self.file;
        let flaws = FlawPreset::named(f.physics.preset);
        FlockingConfig {
            tick_s: *f.run.tick_s.get_ref(),
            t_upd: flaws.t_upd,
            r_c: flaws.r_c,
            t_del: flaws.t_del,
            r_coll: flaws.r_coll,
            region_walls: f.planner.region_walls,
            waypoints: f.scenario.route(&self.site),
        }
    }

    /// How long a lockstep mission flies (`run.ticks`, `run.until_done`).
    pub fn horizon(&self) -> Horizon {
        Horizon {
            ticks: *self.file.run.ticks.get_ref(),
            until_done: *self.file.run.until_done.get_ref(),
        }
    }

    /// The configuration of the world: the team, its start over the site, the flaws.
    pub fn world_config(&self) -> WorldConfig {
        let f = &self.file;
        WorldConfig {
            robots: *f.scenario.robots.get_ref() as usize,
            start: f.scenario.start_of(&self.site),
            spacing: *f.scenario.spacing.get_ref(),
            tick_s: *f.run.tick_s.get_ref(),
            flaws: FlawPreset::named(f.physics.preset),
            seed: f.seed,
        }
    }

    /// The world at tick 0: the team over the site, with the agent model of `physics.model`.
    pub fn world(&self) -> anyhow::Result<World> {
        let mut world = World::on_site(self.world_config(), &self.site)?;
        if *self.file.physics.model.get_ref() == AgentModel::Quadrotor {
            world.use_quadrotors(&self.file.physics.quadrotor_params())?;
        }
        Ok(world)
    }

    /// The fixed preference (`[preference]`), flown without a learner.
    pub fn fixed_preference(&self) -> anyhow::Result<HumanPreference> {
        HumanPreference::physical(self.file.preference.physical())
            .ok_or_else(|| anyhow::anyhow!("preference.fixed is not finite"))
    }

    /// The learner's online adapter, from the model file (`learner.model`), with
    /// `learner.alpha` (else the model's own, else 0.5), `inner_steps` and `buffer`.
    pub fn adapter(&self) -> anyhow::Result<OnlineAdapter<f32>> {
        let l = &self.file.learner;
        let path = l.model_path(&self.base_dir);
        let model = mpl_learner::Model::load(&path, &mpl_learner::Mlp::paper())?;
        let alpha = l
            .alpha
            .as_ref()
            .map(|a| *a.get_ref())
            .or(model.alpha())
            .unwrap_or(0.5);
        let adapter = OnlineAdapter::new(
            model.mlp,
            &model.params,
            alpha,
            *l.inner_steps.get_ref() as usize,
            *l.buffer.get_ref() as usize,
        )
        .with_buffer_policy(l.policy());
        // A Meta-SGD model steps with its learned step sizes (learner.alpha does not apply).
        Ok(match &model.step_sizes {
            Some(steps) => adapter.with_step_sizes(steps),
            None => adapter,
        })
    }
}
