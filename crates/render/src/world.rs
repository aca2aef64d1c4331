//! Which world a track's scene is built as.
//!
//! [`World::Clean`] is the scene lanekeep drew first, kept pixel for pixel so that every
//! figure taken with it can be rerun: one asphalt, one grass, flat to the horizon, sparse
//! trees and posts ([`crate::clean`]). [`World::Varied`] is VBS3's kind of country within
//! the thesis's conditions ([`crate::varied`]).

use lanekeep_track::Track;

use crate::clean::build_clean;
use crate::config::{SceneConfig, World};
use crate::scene::Scene;
use crate::varied::build_varied;

/// Builds the scene of `track`, seen by a camera whose far plane is `far_m` away: the road
/// goes on past the target for that far where it can ([`crate::run_out_length`]), so that no view
/// from the route sees it end.
pub fn build_scene(track: &Track, cfg: &SceneConfig, far_m: f64) -> Scene {
    build_scene_seen_from(track, cfg, far_m, f64::INFINITY)
}

/// [`build_scene`] for cameras no higher than `eye_m` above the road: the tops of the
/// varied world's objects above that are left out, since no such camera sees them (it
/// stands on the road, which is flat).
pub fn build_scene_seen_from(track: &Track, cfg: &SceneConfig, far_m: f64, eye_m: f64) -> Scene {
    match cfg.kind {
        World::Clean => build_clean(track, cfg, far_m),
        World::Varied => build_varied(track, cfg, far_m, eye_m),
    }
}
