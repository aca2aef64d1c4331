//! Renderers on worker threads: every thread keeps the renderers it has made (one per
//! track, camera, world and backend), so a rayon pool renders in parallel with one wgpu device
//! per thread. A renderer is taken out of the cache while it is in use: a thread that
//! steals another job while waiting (rayon does, inside candle's and the kernels' parallel
//! loops) makes its own rather than sharing one. Frames do not depend on which renderer
//! drew them.

use std::cell::RefCell;
use std::mem::ManuallyDrop;

use lanekeep_render::{Backend, CameraConfig, Renderer, SceneConfig};
use lanekeep_track::Track;

use crate::error::Result;

/// What a camera sees, and how: its configuration, the world it looks at and the
/// graphics API that draws it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sight<'a> {
    /// The camera.
    pub camera: &'a CameraConfig,
    /// The world (varied or clean, its seed and light).
    pub world: &'a SceneConfig,
    /// The graphics API.
    pub backend: Backend,
}

struct Cached {
    backend: Backend,
    world: SceneConfig,
    renderer: Renderer,
}

thread_local! {
    // Never dropped: wgpu's device teardown touches its own thread-locals, which may
    // already be gone when a thread exits (a panic in debug builds). A pool thread lives
    // as long as the process; a short-lived thread leaks at most CACHE renderers.
    static RENDERERS: ManuallyDrop<RefCell<Vec<Cached>>> =
        const { ManuallyDrop::new(RefCell::new(Vec::new())) };
}

/// Most renderers a thread keeps.
const CACHE: usize = 4;

/// Calls `f` with this thread's renderer for `track` seen through `sight` (made on first
/// use).
pub fn with_renderer<T>(
    track: &Track,
    sight: Sight<'_>,
    f: impl FnOnce(&mut Renderer) -> Result<T>,
) -> Result<T> {
    let taken = RENDERERS.with(|c| {
        let mut v = c.borrow_mut();
        v.iter()
            .position(|r| {
                r.backend == sight.backend
                    && r.world == *sight.world
                    && r.renderer.track_source() == track.source()
                    && r.renderer.camera() == sight.camera
            })
            .map(|i| v.remove(i))
    });
    let mut cached = match taken {
        Some(c) => c,
        None => Cached {
            backend: sight.backend,
            world: *sight.world,
            renderer: Renderer::new(track, sight.camera, sight.world, sight.backend)?,
        },
    };
    let out = f(&mut cached.renderer);
    RENDERERS.with(|c| {
        let mut v = c.borrow_mut();
        if v.len() >= CACHE {
            v.remove(0);
        }
        v.push(cached);
    });
    out
}

/// The adapter this process renders with under `sight`'s backend.
pub fn adapter_name(track: &Track, sight: Sight<'_>) -> Result<String> {
    with_renderer(track, sight, |r| Ok(r.adapter().to_string()))
}
