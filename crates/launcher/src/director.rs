//! Who decides a run's episodes: the launch file's one supervisor ([`OneEpisode`], `mpl
//! launch`) or a series of missions served one after another (`mpl eval`).

use std::path::Path;

use mpl_runtime::Publisher;
use mpl_schema::{Episode, EpisodeKind};

use mpl_config::launch_file::Loaded;

/// Publishes the `episode` messages of a run while the launcher supervises it.
pub trait Director {
    /// The first episode, once every service is ready.
    fn begin(&mut self, episodes: &mut Publisher<Episode>) -> anyhow::Result<()>;
    /// The running episode again (a restarted service waits for it).
    fn announce(&mut self, episodes: &mut Publisher<Episode>) -> anyhow::Result<()>;
    /// Called every supervision round (about every 5 ms): may start the next episode.
    fn poll(&mut self, _episodes: &mut Publisher<Episode>, _run_dir: &Path) -> anyhow::Result<()> {
        Ok(())
    }
    /// True when the launcher shows its own bar of physics ticks.
    fn tick_bar(&self) -> bool {
        true
    }
    /// True when the launcher prints its start-up and exit lines.
    fn chatty(&self) -> bool {
        true
    }
}

/// Publishes a start for `user_id` (index `user_index`, `seed`, method index `method`).
pub fn publish_start(
    episodes: &mut Publisher<Episode>,
    user_id: &str,
    user_index: u64,
    seed: u64,
    method: u32,
) -> anyhow::Result<()> {
    episodes.publish(0, 0, |e| {
        e.kind = EpisodeKind::Start as u32;
        e.method = method;
        e.seed = seed;
        e.user_index = user_index;
        mpl_schema::write_id(&mut e.user_id, user_id);
    })?;
    Ok(())
}

/// Publishes an episode stop (a series then ends).
pub fn publish_stop(episodes: &mut Publisher<Episode>) -> anyhow::Result<()> {
    episodes.publish(0, 0, |e| {
        e.kind = EpisodeKind::Stop as u32;
        e.method = 0;
        e.seed = 0;
        e.user_index = 0;
        e.user_id = [0; mpl_schema::ID_LEN];
    })?;
    Ok(())
}

/// `mpl launch`: the launch file's supervisor, one episode.
pub struct OneEpisode<'a> {
    /// The launch file.
    pub loaded: &'a Loaded,
}

impl Director for OneEpisode<'_> {
    fn begin(&mut self, episodes: &mut Publisher<Episode>) -> anyhow::Result<()> {
        self.announce(episodes)
    }

    fn announce(&mut self, episodes: &mut Publisher<Episode>) -> anyhow::Result<()> {
        let f = &self.loaded.file;
        let index = f
            .oracle
            .sample
            .as_ref()
            .map(|s| u64::from(s.get_ref().index))
            .unwrap_or(0);
        publish_start(episodes, &self.loaded.user.id, index, f.seed, 0)
    }
}

/// A host that does not own the run (`mpl launch --host`, not physics' host): the owner's
/// launcher publishes the episodes, which reach this host's services through the tunnel.
pub struct Follower;

impl Director for Follower {
    fn begin(&mut self, _episodes: &mut Publisher<Episode>) -> anyhow::Result<()> {
        Ok(())
    }

    fn announce(&mut self, _episodes: &mut Publisher<Episode>) -> anyhow::Result<()> {
        Ok(())
    }
}
