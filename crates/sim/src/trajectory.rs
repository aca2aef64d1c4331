//! The one trajectory CSV format, written by `lanekeep drive` and by the experiment's
//! evaluation rounds and read back (by the report's maps) by column name, never by
//! position. Values are printed with `{}`, the shortest text that parses back to the same
//! `f64`, so a written trajectory reads back bit for bit.

use std::fmt::Write as _;

use crate::episode::TrajectoryPoint;

/// The header row: one column per [`TrajectoryPoint`] field, in this order.
pub const TRAJECTORY_HEADER: &str = "t_s,x_m,y_m,yaw_rad,speed_mps,s_m,lateral_m,heading_error_rad,steer,wheel_angle_rad,odometer_m";

/// `points` as CSV text with [`TRAJECTORY_HEADER`].
pub fn trajectory_csv(points: &[TrajectoryPoint]) -> String {
    let mut s = String::with_capacity(64 * (points.len() + 1));
    s.push_str(TRAJECTORY_HEADER);
    s.push('\n');
    for p in points {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{}",
            p.t,
            p.x,
            p.y,
            p.yaw,
            p.speed,
            p.s,
            p.lateral,
            p.heading_error,
            p.steer,
            p.wheel_angle,
            p.odometer
        );
    }
    s
}

/// Parses CSV text written by [`trajectory_csv`]: columns are found by their names in
/// the header (any order, extra columns ignored). Errors give the line and the column.
pub fn parse_trajectory_csv(text: &str) -> Result<Vec<TrajectoryPoint>, String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or("empty: no header row")?
        .split(',')
        .collect();
    let names: Vec<&str> = TRAJECTORY_HEADER.split(',').collect();
    let mut index = [0usize; 11];
    for (k, name) in names.iter().enumerate() {
        index[k] = header
            .iter()
            .position(|h| h.trim() == *name)
            .ok_or_else(|| format!("line 1: no column {name:?}"))?;
    }
    let mut out = Vec::new();
    for (n, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        let mut v = [0f64; 11];
        for (k, &i) in index.iter().enumerate() {
            let f = fields
                .get(i)
                .ok_or_else(|| format!("line {}: no value for {}", n + 2, names[k]))?;
            v[k] = f
                .trim()
                .parse()
                .map_err(|_| format!("line {}: {}: {f:?} is not a number", n + 2, names[k]))?;
        }
        out.push(TrajectoryPoint {
            t: v[0],
            x: v[1],
            y: v[2],
            yaw: v[3],
            speed: v[4],
            s: v[5],
            lateral: v[6],
            heading_error: v[7],
            steer: v[8],
            wheel_angle: v[9],
            odometer: v[10],
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trajectory_reads_back_bit_for_bit_by_column_name() {
        let p = TrajectoryPoint {
            t: 0.1,
            x: 1.0 / 3.0,
            y: -2.5e-17,
            yaw: std::f64::consts::PI,
            speed: 5.555_555_555_555_556,
            s: 12.0,
            lateral: -0.0,
            heading_error: 1e-300,
            steer: 0.25,
            wheel_angle: -0.1,
            odometer: 12.000_000_001,
        };
        let text = trajectory_csv(&[p, p]);
        assert_eq!(parse_trajectory_csv(&text).unwrap(), vec![p, p]);
        // Columns in another order, with an extra one: still found by name.
        let shuffled = "x_m,extra,y_m,t_s,yaw_rad,speed_mps,s_m,lateral_m,heading_error_rad,steer,wheel_angle_rad,odometer_m\n7,?,8,1,0,0,0,0,0,0,0,0\n";
        let q = parse_trajectory_csv(shuffled).unwrap();
        assert_eq!((q[0].x, q[0].y, q[0].t), (7.0, 8.0, 1.0));
        let e = parse_trajectory_csv("t_s,x_m\n1,2\n").unwrap_err();
        assert!(e.contains("no column \"y_m\""), "{e}");
        let e = parse_trajectory_csv(&text.replace("0.25", "abc")).unwrap_err();
        assert!(e.contains("line 2: steer"), "{e}");
    }
}
