//! Rendering against the camera model, a committed golden image, and the crop + resize
//! pipeline. Needs a graphics adapter: Mesa's llvmpipe/lavapipe on machines without a GPU
//! (`.ci/run` installs them).

use std::path::{Path, PathBuf};

use lanekeep_render::{
    Backend, CameraConfig, CameraPose, Drawing, Image, PAINT_HEIGHT_M, Renderer, SceneConfig,
    Shading, World, preprocess, project_to_pixel, run_out_length,
};
use lanekeep_track::{Limits, Track};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn fixture(name: &str) -> Track {
    Track::load(repo().join(format!("tests/fixtures/{name}.toml"))).unwrap()
}

fn renderer(t: &Track) -> Renderer {
    Renderer::new(
        t,
        &CameraConfig::default(),
        &SceneConfig::default(),
        Backend::Auto,
    )
    .expect("a graphics adapter (install mesa-vulkan-drivers or libegl-mesa0)")
}

fn pose_at(t: &Track, cam: &CameraConfig, s: f64, offset: f64) -> CameraPose {
    let (x, y) = t.offset_point(s, t.right_lane_offset() + offset);
    CameraPose::on_car(cam, x, y, t.point_at(s).heading)
}

fn is_paint(p: [u8; 3]) -> bool {
    p.iter().all(|&c| c > 170)
}

/// Columns of painted pixels in `row` within `radius` of `col`.
fn paint_near(img: &Image, row: u32, col: f64, radius: i64) -> Vec<i64> {
    (-radius..=radius)
        .map(|d| col.round() as i64 + d)
        .filter(|&c| c >= 0 && c < i64::from(img.width) && is_paint(img.pixel(c as u32, row)))
        .collect()
}

/// Where the centre line and the right edge line cross the row showing ground 12 m ahead,
/// as the camera model predicts and as the renderer draws them.
fn lines(r: &mut Renderer, t: &Track, s_car: f64, offset: f64) -> ((f64, f64), (f64, f64)) {
    let cam = *r.camera();
    let pose = pose_at(t, &cam, s_car, offset);
    let frame = r.render_frame(&pose).unwrap();
    let ahead = s_car + 12.0;
    let (cx, cy) = t.offset_point(ahead, 0.0);
    let (ex, ey) = t.offset_point(ahead, -t.edge_line_offset());
    // Paint sits a little above the ground; the pixel row that contains the projection.
    let z = f64::from(PAINT_HEIGHT_M);
    let (ccol, crow) = project_to_pixel(&cam, &pose, [cx, cy, z]).unwrap();
    let (ecol, _) = project_to_pixel(&cam, &pose, [ex, ey, z]).unwrap();
    let row = crow.floor() as u32;
    let found = |col: f64| {
        let hits = paint_near(&frame, row, col, 15);
        assert!(
            !hits.is_empty(),
            "no paint near column {col:.1} in row {row}"
        );
        hits.iter().sum::<i64>() as f64 / hits.len() as f64
    };
    ((ccol, found(ccol)), (ecol, found(ecol)))
}

#[test]
fn lane_lines_appear_where_the_camera_model_puts_them() {
    let t = fixture("short_straight");
    let mut r = renderer(&t);
    // Dashes run from s = 9k to 9k + 3: put the car so a dash's middle is 12 m ahead.
    let s_car = 27.0 + 1.5 - 12.0;
    let ((c_model, c_seen), (e_model, e_seen)) = lines(&mut r, &t, s_car, 0.0);
    assert!(
        c_seen < 400.0 && e_seen > 400.0,
        "centre {c_seen}, edge {e_seen}"
    );
    assert!(
        (c_seen - c_model).abs() < 2.0,
        "centre line at {c_seen}, model says {c_model}"
    );
    assert!(
        (e_seen - e_model).abs() < 2.0,
        "edge line at {e_seen}, model says {e_model}"
    );
    // Car 0.6 m further left: both lines move right in the image.
    let ((_, c2), (_, e2)) = lines(&mut r, &t, s_car, 0.6);
    assert!(
        c2 > c_seen + 5.0 && e2 > e_seen + 5.0,
        "{c_seen}->{c2}, {e_seen}->{e2}"
    );
    // And 0.6 m to the right: both move left.
    let ((_, c3), (_, e3)) = lines(&mut r, &t, s_car, -0.6);
    assert!(
        c3 < c_seen - 5.0 && e3 < e_seen - 5.0,
        "{c_seen}->{c3}, {e_seen}->{e3}"
    );
}

#[test]
fn sky_above_the_horizon_road_below() {
    let t = fixture("short_straight");
    let mut r = renderer(&t);
    let cam = *r.camera();
    let frame = r.render_frame(&pose_at(&t, &cam, 10.0, 0.0)).unwrap();
    let sky = frame.pixel(400, 5);
    assert!(sky[2] > sky[0] && sky[2] > 180, "sky {sky:?}");
    // Just below the car's bonnet view: asphalt, grey and darker than the sky.
    let road = frame.pixel(400, 590);
    assert!(
        road[0].abs_diff(road[2]) < 20 && road[0] < 120,
        "road {road:?}"
    );
    // The grass verge right of the right edge line, near the bottom right.
    let grass = frame.pixel(795, cam.horizon_row() + 40);
    assert!(
        grass[1] > grass[0] && grass[1] > grass[2],
        "grass {grass:?}"
    );
}

#[test]
fn direct_input_matches_crop_and_resize() {
    // The stated tolerance: mean absolute difference below 4/255 per channel value (about
    // 1.5 %); measured 2.3-2.8 on llvmpipe at 1x supersampling, 1.3 at 2x.
    let t = Track::load(repo().join("tracks/test.toml")).unwrap();
    let mut r = renderer(&t);
    let cam = *r.camera();
    for (s, off) in [(60.0, 0.0), (190.0, 0.4), (700.0, -0.5)] {
        let pose = pose_at(&t, &cam, s, off);
        let direct = r.render_input(&pose).unwrap();
        assert_eq!((direct.width, direct.height), (200, 66));
        let via_frame = preprocess(&r.render_frame(&pose).unwrap(), &cam);
        let mad = direct.mean_abs_diff(&via_frame).unwrap();
        assert!(mad < 4.0, "s = {s}: mean abs difference {mad:.2}");
    }
}

#[test]
fn batched_inputs_equal_single_ones_and_repeat_exactly() {
    let t = fixture("short_curves");
    let mut r = renderer(&t);
    let cam = *r.camera();
    let poses: Vec<_> = (0..5)
        .map(|i| pose_at(&t, &cam, 10.0 + 30.0 * f64::from(i), 0.1))
        .collect();
    let batch = r.render_inputs(&poses).unwrap();
    for (p, b) in poses.iter().zip(&batch) {
        let single = r.render_input(p).unwrap();
        let mad = single.mean_abs_diff(b).unwrap();
        assert!(mad < 0.05, "tile differs from a single render by {mad}");
    }
    assert_eq!(r.render_inputs(&poses).unwrap(), batch);
    // Different poses give different images.
    assert_ne!(batch[0], batch[1]);
}

#[test]
fn golden_model_input() {
    // Committed references at a fixed pose, one a world; LANEKEEP_BLESS=1 rewrites them
    // deliberately. The clean world's is the image it has always been (its pixels must
    // not move, so that figures taken with it can be rerun).
    golden_in(
        SceneConfig::clean(),
        "assets/reference/input-short_curves-s25.png",
    );
    golden_in(
        SceneConfig::default(),
        "assets/reference/input-short_curves-s25-varied.png",
    );
}

/// Tolerance: mean absolute difference below 3/255. GL and Vulkan on Mesa agree exactly;
/// the margin is for GPUs, whose rasterization and float rounding differ slightly.
fn golden_in(world: SceneConfig, file: &str) {
    let t = fixture("short_curves");
    let mut r = Renderer::new(&t, &CameraConfig::default(), &world, Backend::Auto).unwrap();
    let cam = *r.camera();
    let img = r.render_input(&pose_at(&t, &cam, 25.0, 0.2)).unwrap();
    let golden = repo().join(file);
    if std::env::var_os("LANEKEEP_BLESS").is_some() {
        std::fs::create_dir_all(golden.parent().unwrap()).unwrap();
        std::fs::write(&golden, img.to_png().unwrap()).unwrap();
    }
    let want = Image::load_png(&golden).expect("golden image (bless with LANEKEEP_BLESS=1)");
    let mad = img
        .mean_abs_diff(&want)
        .expect("same size as the golden image");
    assert!(
        mad < 3.0,
        "model input differs from {} by {mad:.2}/255 (adapter {})",
        golden.display(),
        r.adapter()
    );
}

#[test]
fn loading_another_track_equals_a_fresh_renderer() {
    let (a, b) = (fixture("short_straight"), fixture("short_curves"));
    let mut reused = renderer(&a);
    let cam = *reused.camera();
    reused.render_input(&pose_at(&a, &cam, 10.0, 0.0)).unwrap();
    reused.load_track(&b);
    assert_eq!(reused.track_source(), b.source());
    let pose = pose_at(&b, &cam, 40.0, 0.0);
    assert_eq!(
        reused.render_input(&pose).unwrap(),
        renderer(&b).render_input(&pose).unwrap()
    );
}

/// The tracks the repository ships, under `tracks/`.
const SHIPPED_TRACKS: [&str; 6] = [
    "train1",
    "train2",
    "test",
    "extrapolation/train1",
    "extrapolation/train2",
    "extrapolation/test",
];

/// A straight route of `m` metres.
fn straight(m: f64) -> Track {
    let text = format!("name = \"straight\"\n[[element]]\ntype = \"straight\"\nlength_m = {m}\n");
    Track::from_toml_str(&text, Path::new("straight.toml"), &Limits::default()).unwrap()
}

#[test]
fn the_road_goes_on_past_the_target() {
    // Near the target of a 100 m straight the camera sees what it sees at the same place on
    // a 600 m one: road, lines and posts to the far plane, not asphalt ending at grass
    // (trained policies steered away from that end and drew takeovers in its last metres).
    // Without trees, whose run-out stream differs, the two clean scenes differ only in
    // where their chunks are cut, so the images agree to a few pixels at chunk seams; the
    // varied world's verges and shoulders take every few stations from each chunk's cut,
    // so theirs agree to a fraction of a level.
    for (kind, limit) in [(World::Clean, 0.05), (World::Varied, 1.0)] {
        run_out_matches(
            SceneConfig {
                kind,
                tree_spacing_m: 0.0,
                ..SceneConfig::default()
            },
            limit,
        );
    }
}

fn run_out_matches(scene: SceneConfig, limit: f64) {
    let cam = CameraConfig::default();
    let (short, long) = (straight(100.0), straight(600.0));
    let mut near_end = Renderer::new(&short, &cam, &scene, Backend::Auto).unwrap();
    let mut far_from_end = Renderer::new(&long, &cam, &scene, Backend::Auto).unwrap();
    for s in [60.0, 89.0, 99.5] {
        let pose = pose_at(&short, &cam, s, 0.0);
        assert_eq!(pose, pose_at(&long, &cam, s, 0.0));
        let (a, b) = (
            near_end.render_frame(&pose).unwrap(),
            far_from_end.render_frame(&pose).unwrap(),
        );
        let mad = a.mean_abs_diff(&b).unwrap();
        let (a, b) = (
            near_end.render_input(&pose).unwrap(),
            far_from_end.render_input(&pose).unwrap(),
        );
        let mad_input = a.mean_abs_diff(&b).unwrap();
        eprintln!("s = {s}: frame {mad:.4}/255, input {mad_input:.4}/255");
        assert!(
            mad < limit && mad_input < limit,
            "{:?} world, at s = {s} m, 100 m route against 600 m: frame {mad:.3}/255, input \
             {mad_input:.3}/255",
            scene.kind
        );
    }
}

#[test]
fn the_shipped_tracks_run_out_as_far_as_the_camera_sees() {
    let far = CameraConfig::default().far_m;
    for name in SHIPPED_TRACKS {
        let t = Track::load(repo().join(format!("tracks/{name}.toml"))).unwrap();
        assert_eq!(run_out_length(&t, far), far, "tracks/{name}.toml");
    }
    for name in [
        "short_curves",
        "short_left",
        "short_sharp",
        "short_straight",
    ] {
        assert_eq!(
            run_out_length(&fixture(name), far),
            far,
            "tests/fixtures/{name}.toml"
        );
    }
}

#[test]
fn the_run_out_leaves_the_routes_own_scene_as_it_was() {
    // The ground and the route's own chunks hold the same triangles with or without the
    // run-out: no tree moved or dropped, no marking changed, and the ground's corners stay
    // (a ground grown to hold the run-out moved the grass's pixels along the whole route
    // by their last bit). So a view that does not reach past the target draws what it
    // drew before the run-out existed.
    use lanekeep_render::build_scene;
    let far = CameraConfig::default().far_m;
    for name in SHIPPED_TRACKS {
        let t = Track::load(repo().join(format!("tracks/{name}.toml"))).unwrap();
        // The clean world's property (the varied one's terrain and objects are placed for
        // the whole scenery, run-out included).
        let cfg = SceneConfig::clean();
        // A run-out of 0 builds the scene as it was before the run-out existed.
        let (without, with) = (build_scene(&t, &cfg, 0.0), build_scene(&t, &cfg, far));
        let route = without.chunks.len();
        assert!(
            with.chunks.len() > route,
            "tracks/{name}.toml: no run-out chunks"
        );
        let triangles = |sc: &lanekeep_render::Scene, i: usize| -> Vec<[f32; 3]> {
            let c = &sc.chunks[i];
            sc.mesh.indices[c.first_index as usize..][..c.index_count as usize]
                .iter()
                .map(|&k| sc.mesh.vertices[k as usize].position)
                .collect()
        };
        for i in 0..route {
            assert!(
                triangles(&without, i) == triangles(&with, i),
                "tracks/{name}.toml: route chunk {i} changed (0 is the ground)"
            );
        }
    }
}

#[test]
fn auto_never_mixes_vulkan_and_gl() {
    // With both backends open in one process, Mesa's software drivers corrupted the heap
    // in about 1 run in 50. Auto takes Vulkan whenever Vulkan has an adapter, GL only
    // when it has none.
    let t = fixture("short_straight");
    let cam = CameraConfig::default();
    let auto = renderer(&t);
    match Renderer::new(&t, &cam, &SceneConfig::default(), Backend::Vulkan) {
        Ok(vk) => {
            assert!(auto.adapter().contains("Vulkan"), "{}", auto.adapter());
            assert_eq!(auto.adapter(), vk.adapter());
        }
        Err(_) => assert!(auto.adapter().contains("Gl"), "{}", auto.adapter()),
    }
}

/// `n` poses spread along `t`, off the lane centre and turned away from the route by
/// turns, so that chunks sit at every edge of the view.
fn poses_along(t: &Track, cam: &CameraConfig, n: usize) -> Vec<CameraPose> {
    (0..n)
        .map(|i| {
            let s = t.length() * i as f64 / n as f64;
            let offset = [-1.5, 0.0, 1.5][i % 3];
            let turn = [-25.0f64, 0.0, 10.0, 25.0][i % 4].to_radians();
            let (x, y) = t.offset_point(s, t.right_lane_offset() + offset);
            CameraPose::on_car(cam, x, y, t.point_at(s).heading + turn)
        })
        .collect()
}

/// What the pixel-identity tests render: a fixture with a sharp curve and the training
/// track, each with its renderer and 120 poses along it.
fn identity_cases() -> impl Iterator<Item = (Track, Renderer, Vec<CameraPose>)> {
    [
        fixture("short_sharp"),
        Track::load(repo().join("tracks/train1.toml")).unwrap(),
    ]
    .into_iter()
    .flat_map(|t| {
        // Both worlds, the varied one on a steep, short relief too: the varied one draws
        // with back-face culling, its shadows are geometry of the scene, a relief lifts
        // the geometry and tilts the camera (culling must still keep what a lifted view
        // sees), and every one must keep every identity.
        let relief = SceneConfig {
            relief_m: 3.0,
            relief_wavelength_m: 60.0,
            ..SceneConfig::default()
        };
        [SceneConfig::clean(), SceneConfig::default(), relief].map(|world| {
            let cam = CameraConfig::default();
            let r = Renderer::new(&t, &cam, &world, Backend::Auto).unwrap();
            let poses = poses_along(&t, &cam, 120);
            (t.clone(), r, poses)
        })
    })
}

/// What the pixel-identity tests compare: `poses` as single model inputs, the first 9
/// as one batch, and 4 of them as full frames; the triangles the singles drew, and the
/// fragment entry point every one of those renders ran.
struct Renders {
    singles: Vec<Image>,
    batched: Vec<Image>,
    frames: Vec<Image>,
    triangles: usize,
    fragment: &'static str,
}

fn render_all(r: &mut Renderer, poses: &[CameraPose]) -> Renders {
    let mut triangles = 0;
    let mut ran = Vec::new();
    let singles = poses
        .iter()
        .map(|p| {
            let img = r.render_input(p).unwrap();
            triangles += r.drawn_triangles();
            ran.push(r.fragment_entry_point());
            img
        })
        .collect();
    let batched = r.render_inputs(&poses[..9]).unwrap();
    ran.push(r.fragment_entry_point());
    let frames = poses
        .iter()
        .step_by(poses.len() / 4)
        .map(|p| {
            let img = r.render_frame(p).unwrap();
            ran.push(r.fragment_entry_point());
            img
        })
        .collect();
    let fragment = ran[0].expect("a render records its fragment entry point");
    assert!(
        ran.iter().all(|f| *f == Some(fragment)),
        "one shading, but the renders ran {ran:?}"
    );
    Renders {
        singles,
        batched,
        frames,
        triangles,
        fragment,
    }
}

/// Every image of `got` is `want`'s, bit for bit.
fn assert_same_pixels(want: &Renders, got: &Renders, t: &Track) {
    let track = t.source().display();
    for (i, (x, y)) in want.singles.iter().zip(&got.singles).enumerate() {
        assert!(x == y, "{track}: model input {i} differs");
    }
    assert!(
        want.batched == got.batched,
        "{track}: a batch of inputs differs"
    );
    for (i, (x, y)) in want.frames.iter().zip(&got.frames).enumerate() {
        assert!(x == y, "{track}: full frame {i} differs");
    }
}

#[test]
fn culled_reversed_drawing_draws_fewer_triangles_and_the_same_pixels() {
    // Drawing::Culled also draws in reverse order with the depth test `LessEqual`
    // (crate::order), against AllAhead's build order with `Less`: the same surface must
    // win every pixel, ties between coplanar triangles included (no pose here puts a
    // fragment on the far plane; order.rs's unit test covers that case).
    let (mut ahead, mut framed) = (0, 0);
    for (t, mut r, poses) in identity_cases() {
        // What the view volume skips is never seen, and the order does not change which
        // fragment wins: every image is the same, bit for bit.
        r.set_drawing(Drawing::AllAhead);
        let a = render_all(&mut r, &poses);
        r.set_drawing(Drawing::Culled);
        let b = render_all(&mut r, &poses);
        ahead += a.triangles;
        framed += b.triangles;
        assert_same_pixels(&a, &b, &t);
    }
    // And the renderer does skip: summed over the model inputs, far fewer triangles are
    // submitted.
    assert!(
        framed * 10 < ahead * 8,
        "{framed} triangles drawn against {ahead}"
    );
}

#[test]
fn uniform_shading_gives_the_reference_shadings_pixels() {
    // Shading::Uniform weights two noise lookups by the material where the reference
    // branches (shaders/scene.wgsl): weights of 1 and 0 must leave every pixel's colour
    // exactly as the branch computed it, on grass, asphalt, paint and roadside objects,
    // near and far, in single inputs, batches and full frames.
    for (t, mut r, poses) in identity_cases() {
        r.set_shading(Shading::Reference);
        let want = render_all(&mut r, &poses);
        r.set_shading(Shading::Uniform);
        let got = render_all(&mut r, &poses);
        // Two shaders ran, not one twice (set_shading reaches the pipelines).
        assert_eq!((want.fragment, got.fragment), ("fs_reference", "fs_main"));
        assert_same_pixels(&want, &got, &t);
        // The frames hold paint as well as grass and asphalt: every material is compared.
        let paint = got
            .frames
            .iter()
            .flat_map(|f| f.rgb.chunks(3))
            .filter(|p| is_paint([p[0], p[1], p[2]]))
            .count();
        assert!(
            paint > 100,
            "{}: {paint} paint pixels",
            t.source().display()
        );
    }
}

/// The adapter's line names the driver's version: for Mesa's software rasterisers
/// (llvmpipe, lavapipe) Mesa's release, which goes into the golden tables' platform key
/// (two Mesa releases on one LLVM can draw other pixels).
#[test]
fn the_adapter_names_its_drivers_version() {
    let t = fixture("short_straight");
    let r = renderer(&t);
    let a = r.adapter();
    eprintln!("adapter: {a}");
    if a.starts_with("llvmpipe") || a.starts_with("lavapipe") {
        assert!(a.contains("Mesa "), "{a}");
    }
}
