//! A house ready for episodes: the scene with its renderer, occupancy grid and sight-line map,
//! built once per scene seed and shared (read-only) by every environment that visits it.

use super::episode::EpisodeGoal;
use super::target::{GoalTarget, TargetError};
use super::visibility::OcclusionMap;
use crate::nav::{NavConfig, OccupancyGrid};
use crate::render::Renderer;
use crate::scene::Scene;
use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};

/// One house and everything derived from it that episodes need.
#[derive(Debug)]
pub struct World {
    /// The house.
    pub scene: Scene,
    /// Its renderer.
    pub renderer: Renderer,
    /// Where the agent may stand.
    pub grid: OccupancyGrid,
    /// What blocks sight at camera height (ObjectNav visibility).
    pub occlusion: OcclusionMap,
    /// Resolved category and room-type goals (at most 12 per house), reused by every episode.
    region_targets: Mutex<HashMap<String, Arc<GoalTarget>>>,
    /// The last few resolved goal positions, so an episode generated and then reset at once
    /// computes its distance field once.
    pose_targets: Mutex<VecDeque<Arc<GoalTarget>>>,
}

/// Goal positions remembered per house.
const POSE_TARGETS_KEPT: usize = 8;

impl World {
    /// Generates the house of `seed` and prepares it.
    pub fn generate(seed: u64, nav: &NavConfig) -> World {
        World::from_scene(Scene::generate(seed), nav)
    }

    /// Prepares a given scene (e.g. one loaded from a file).
    pub fn from_scene(scene: Scene, nav: &NavConfig) -> World {
        let renderer = Renderer::new(&scene);
        let grid = OccupancyGrid::from_scene(&scene, nav);
        let occlusion = OcclusionMap::new(&scene);
        World {
            scene,
            renderer,
            grid,
            occlusion,
            region_targets: Mutex::new(HashMap::new()),
            pose_targets: Mutex::new(VecDeque::new()),
        }
    }
}

impl World {
    /// The goal resolved in this house: category and room-type goals are computed once per
    /// house and shared; the last few goal positions are remembered.
    pub fn target(&self, goal: &EpisodeGoal) -> Result<Arc<GoalTarget>, TargetError> {
        let key = match goal {
            EpisodeGoal::Pose { .. } => {
                let recent = self
                    .pose_targets
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .iter()
                    .find(|t| t.goal == *goal)
                    .cloned();
                if let Some(t) = recent {
                    return Ok(t);
                }
                let target = Arc::new(GoalTarget::resolve(self, goal)?);
                let mut kept = self.pose_targets.lock().unwrap_or_else(|e| e.into_inner());
                kept.push_back(target.clone());
                while kept.len() > POSE_TARGETS_KEPT {
                    kept.pop_front();
                }
                return Ok(target);
            }
            EpisodeGoal::Object { category } => format!("object/{}", category.name()),
            EpisodeGoal::Room { room_type } => format!("room/{}", room_type.name()),
        };
        let cached = self
            .region_targets
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&key)
            .cloned();
        if let Some(t) = cached {
            return Ok(t);
        }
        let target = Arc::new(GoalTarget::resolve(self, goal)?);
        self.region_targets
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(key, target.clone());
        Ok(target)
    }
}

/// The cached worlds by seed, and their seeds oldest first.
type Slots = (HashMap<u64, Arc<World>>, VecDeque<u64>);

/// Worlds by scene seed, shared between environments and threads, keeping the most recently
/// built `capacity` houses.
#[derive(Debug)]
pub struct WorldCache {
    nav: NavConfig,
    capacity: usize,
    inner: Mutex<Slots>,
}

impl WorldCache {
    /// An empty cache building grids with `nav`, holding at most `capacity` worlds (≥ 1).
    pub fn new(nav: NavConfig, capacity: usize) -> WorldCache {
        WorldCache {
            nav,
            capacity: capacity.max(1),
            inner: Mutex::new((HashMap::new(), VecDeque::new())),
        }
    }

    /// The grid settings worlds are built with.
    pub fn nav(&self) -> &NavConfig {
        &self.nav
    }

    /// The world of `seed`, built on first use. Building happens outside the lock, so threads
    /// needing different houses do not wait for each other.
    pub fn get(&self, seed: u64) -> Arc<World> {
        if let Some(w) = self.lock().0.get(&seed) {
            return w.clone();
        }
        let world = Arc::new(World::generate(seed, &self.nav));
        let mut guard = self.lock();
        let (map, order) = &mut *guard;
        if let Some(w) = map.get(&seed) {
            return w.clone();
        }
        map.insert(seed, world.clone());
        order.push_back(seed);
        while order.len() > self.capacity {
            if let Some(old) = order.pop_front() {
                map.remove(&old);
            }
        }
        world
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Slots> {
        // A panic while holding the lock leaves the map consistent (inserts are atomic).
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}
