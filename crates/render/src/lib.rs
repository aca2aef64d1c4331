//! The lanekeep camera: offscreen wgpu rendering of a track's road scene.
//!
//! [`Renderer`] builds the scene from a [`lanekeep_track::Track`] in one of two worlds
//! ([`World`]): the varied one (asphalt that changes along the route with patches, cracks
//! and wear, shoulders and verges that vary, rolling terrain, trees, bushes, forest
//! edges, poles, signs and guard rails with their shadows on the road) or the clean one
//! (grey asphalt with solid white edge lines and a dashed white centre line, textured
//! grass, sparse seeded posts and trees), both under a clear sky with distance haze and
//! sunlight, and renders
//! it from a car-mounted camera ([`CameraConfig`], [`CameraPose`]): the full 800x600 frame,
//! or the 66x200 model input directly (only the region below the horizon, supersampled
//! and box-filtered), one view or many per submission.
//!
//! It runs headless with no display and no GPU, on Mesa's software rasterizers (Vulkan
//! lavapipe or GL llvmpipe through EGL), and on a GPU where one exists; [`Backend`] picks
//! or forces the API. [`preprocess()`] is the thesis's figure 3.4 pipeline on a full frame
//! (crop above the horizon, resize to 66x200), against which the direct path is tested.
//!
//! The crate depends on `track` only: callers turn a car pose into a [`CameraPose`].

pub mod camera;
mod clean;
mod config;
mod drape;
pub mod error;
pub mod frustum;
mod gpu;
mod mesh;
pub mod order;
mod pavement;
pub mod preprocess;
mod props;
mod relief;
pub mod run_out;
mod scene;
mod shadow;
mod terrain;
mod varied;
mod world;

pub use camera::{CameraConfig, CameraPose, Mat4, project_to_pixel};
pub use config::{
    DEFAULT_RELIEF_M, DEFAULT_RELIEF_WAVELENGTH_M, MAX_RELIEF_M, SceneConfig, World, sun_direction,
};
pub use error::{RenderError, Result};
pub use frustum::Frustum;
pub use gpu::{Backend, Drawing, Renderer, Shading};
pub use mesh::{Mesh, PAINT_HEIGHT_M, SKY, Vertex};
pub use preprocess::{Image, box_downsample, crop_below_horizon, preprocess, resize};
pub use run_out::run_out_length;
pub use scene::{Chunk, GROUP_TRIANGLES, Group, Scene};
pub use world::{build_scene, build_scene_seen_from};
