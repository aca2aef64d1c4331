//! Renderers on worker threads: every thread keeps the renderers it has made (one per
//! track, camera and backend), so a rayon pool renders in parallel with one wgpu device
//! per thread. A renderer is taken out of the cache while it is in use: a thread that
//! steals another job while waiting (rayon does, inside candle's and the kernels' parallel
//! loops) makes its own rather than sharing one. Frames do not depend on which renderer
//! drew them.

use std::cell::RefCell;
use std::mem::ManuallyDrop;

use lanekeep_render::{Backend, CameraConfig, Renderer, SceneConfig};
use lanekeep_track::Track;

use crate::error::Result;

struct Cached {
    backend: Backend,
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

/// Calls `f` with this thread's renderer for `track` (made on first use).
pub fn with_renderer<T>(
    track: &Track,
    camera: &CameraConfig,
    backend: Backend,
    f: impl FnOnce(&mut Renderer) -> Result<T>,
) -> Result<T> {
    let taken = RENDERERS.with(|c| {
        let mut v = c.borrow_mut();
        v.iter()
            .position(|r| {
                r.backend == backend
                    && r.renderer.track_source() == track.source()
                    && r.renderer.camera() == camera
            })
            .map(|i| v.remove(i))
    });
    let mut cached = match taken {
        Some(c) => c,
        None => Cached {
            backend,
            renderer: Renderer::new(track, camera, &SceneConfig::default(), backend)?,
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

/// The adapter this process renders with under `backend`.
pub fn adapter_name(track: &Track, camera: &CameraConfig, backend: Backend) -> Result<String> {
    with_renderer(track, camera, backend, |r| Ok(r.adapter().to_string()))
}
