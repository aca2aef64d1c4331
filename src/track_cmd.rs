//! `lanekeep track info` and `lanekeep track map`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Result;
use lanekeep_report::{MapOptions, write_map};
use lanekeep_track::{ElementKind, Track};
use serde::Serialize;

#[derive(Serialize)]
struct Curve {
    element: usize,
    kind: &'static str,
    start_s_m: f64,
    length_m: f64,
    direction: &'static str,
    min_radius_m: f64,
}

#[derive(Serialize)]
struct Info {
    file: String,
    name: String,
    description: String,
    length_m: f64,
    min_radius_m: Option<f64>,
    elements: usize,
    left_curves: usize,
    right_curves: usize,
    total_turning_deg: f64,
    lane_width_m: f64,
    road_width_m: f64,
    curves: Vec<Curve>,
}

fn info_of(path: &Path, t: &Track) -> Info {
    let curves: Vec<Curve> = t
        .elements()
        .iter()
        .enumerate()
        .filter(|(_, e)| e.spec.kind == ElementKind::Arc)
        .map(|(i, e)| Curve {
            element: i + 1,
            kind: e.spec.kind.name(),
            start_s_m: e.start_s,
            length_m: e.spec.length_m,
            direction: if e.spec.curvature_start > 0.0 {
                "left"
            } else {
                "right"
            },
            min_radius_m: 1.0 / e.spec.curvature_start.abs(),
        })
        .collect();
    let r = t.min_radius();
    Info {
        file: path.display().to_string(),
        name: t.name().to_string(),
        description: t.description().to_string(),
        length_m: t.length(),
        min_radius_m: r.is_finite().then_some(r),
        elements: t.elements().len(),
        left_curves: curves.iter().filter(|c| c.direction == "left").count(),
        right_curves: curves.iter().filter(|c| c.direction == "right").count(),
        total_turning_deg: t.total_turning_deg(),
        lane_width_m: t.road().lane_width_m,
        road_width_m: t.road().road_width_m,
        curves,
    }
}

/// `lanekeep track info`.
pub fn info(files: &[PathBuf], json: bool) -> Result<()> {
    let mut infos = Vec::new();
    for f in files {
        let t = Track::load(f)?;
        infos.push(info_of(f, &t));
    }
    if json {
        let text = if infos.len() == 1 {
            serde_json::to_string_pretty(&infos[0])?
        } else {
            serde_json::to_string_pretty(&infos)?
        };
        crate::output::print_out(&format!("{text}\n"))?;
        return Ok(());
    }
    let mut o = String::new();
    for i in &infos {
        let _ = writeln!(o, "{} ({})", i.name, i.file);
        if !i.description.is_empty() {
            let _ = writeln!(o, "  {}", i.description);
        }
        let _ = writeln!(o, "  length            {:.1} m", i.length_m);
        let _ = match i.min_radius_m {
            Some(r) => writeln!(o, "  tightest radius   {r:.1} m"),
            None => writeln!(o, "  tightest radius   none (all straight)"),
        };
        let _ = writeln!(o, "  elements          {}", i.elements);
        let _ = writeln!(
            o,
            "  curves            {} left, {} right",
            i.left_curves, i.right_curves
        );
        let _ = writeln!(o, "  total turning     {:.0} deg", i.total_turning_deg);
        let _ = writeln!(
            o,
            "  lanes             2 x {:.2} m on a {:.2} m road",
            i.lane_width_m, i.road_width_m
        );
        for c in &i.curves {
            let _ = writeln!(
                o,
                "    curve at s = {:7.1} m: {:<5} radius {:6.1} m over {:5.1} m",
                c.start_s_m, c.direction, c.min_radius_m, c.length_m
            );
        }
    }
    crate::output::print_out(&o)
}

/// `lanekeep track map`.
pub fn map(file: &Path, out: &Path, width: u32) -> Result<()> {
    lanekeep_imitation::check_apart(out, &[file], "map")?;
    let t = Track::load(file)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        crate::output::ensure_dir(dir)?;
    }
    let opts = MapOptions {
        width_px: width,
        ..MapOptions::default()
    };
    write_map(&t, &[], &opts, out)?;
    crate::output::print_out(&format!("wrote {}\n", out.display()))?;
    Ok(())
}
