//! The lights of the loaded map for the Viewer: detection on a job, the outline of each light
//! in every projection (flat uv polylines, or points of the perspective view), their labels,
//! the residual shown as B and the export of the extraction ([`crate::lights`]).

use crate::lights::{self, light_name, Detection, Light};
use crate::mapping::Layout;
use crate::model::display::LookAround;
use crate::model::jobs::{JobError, JobProgress};
use crate::model::map::MapData;
use crate::progress::Progress;
use glam::{Vec2, Vec3};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Points on a light's outline.
pub const OUTLINE_POINTS: usize = 96;

/// The lights of `map` (cancellable before it starts; detection itself is one pass).
pub fn detect(map: &MapData, progress: &JobProgress) -> Result<Detection, JobError> {
    progress.update(0.1, "finding lights");
    if progress.cancelled() {
        return Err(JobError::Cancelled);
    }
    Ok(lights::detect(&map.image, map.layout))
}

/// Directions on the circle of angular radius `radius` (radians) around `centre`.
pub fn circle(centre: Vec3, radius: f32) -> Vec<Vec3> {
    let c = centre.normalize_or(Vec3::Y);
    let one_minus_cos = 2.0 * (0.5 * radius).sin().powi(2);
    (0..=OUTLINE_POINTS)
        .map(|k| {
            let phi = std::f32::consts::TAU * k as f32 / OUTLINE_POINTS as f32;
            crate::sampling::warp::cone_direction(c, one_minus_cos, phi)
        })
        .collect()
}

/// Angular radius (radians) of a light's disk.
pub fn radius(light: &Light) -> f32 {
    (0.5 * light.angular_diameter_deg).to_radians() as f32
}

/// A light's outline in a flat projection's uv (`[0, 1]^2`), split where it crosses a seam
/// (the equirect `u = 0/1` line, a cube face's edge into a face elsewhere in the cross).
pub fn outline_flat(light: &Light, layout: Layout) -> Vec<Vec<Vec2>> {
    let centre = Vec3::from(light.direction.map(|c| c as f32));
    let mut lines: Vec<Vec<Vec2>> = vec![Vec::new()];
    let mut last: Option<Vec2> = None;
    for d in circle(centre, radius(light)) {
        let uv = layout.dir_to_uv(d);
        if let Some(p) = last {
            // Neighbouring points of the circle are a few degrees apart: a jump across a
            // good part of the image is a seam.
            if (uv - p).abs().max_element() > 0.2 {
                lines.push(Vec::new());
            }
        }
        lines.last_mut().expect("one line").push(uv);
        last = Some(uv);
    }
    // The circle closes on its first point: a cut circle's last piece goes on into its first.
    if lines.len() >= 2 {
        let first = lines.remove(0);
        lines.last_mut().expect("two lines").extend(first.into_iter().skip(1));
    }
    lines.retain(|l| l.len() >= 2);
    lines
}

/// A light's outline in the perspective view, split where it goes behind the camera.
pub fn outline_perspective(light: &Light, cam: &LookAround, aspect: f32) -> Vec<Vec<Vec2>> {
    let centre = Vec3::from(light.direction.map(|c| c as f32));
    let mut lines: Vec<Vec<Vec2>> = vec![Vec::new()];
    for d in circle(centre, radius(light)) {
        match cam.project(d, aspect) {
            Some(p) => lines.last_mut().expect("one line").push(p),
            None if !lines.last().expect("one line").is_empty() => lines.push(Vec::new()),
            None => {}
        }
    }
    lines.retain(|l| l.len() >= 2);
    lines
}

/// The label drawn beside a light: name, elevation and azimuth, share of the power, and
/// "clipped" when it is.
pub fn label(index: usize, light: &Light) -> String {
    format!(
        "{} · el {:.1}° az {:.1}° · {:.0}%{}",
        light_name(index, light),
        light.elevation_deg,
        light.azimuth_deg,
        100.0 * light.power_share,
        if light.clipped { " · clipped" } else { "" }
    )
}

/// The map with its lights removed, to show as B.
pub fn residual(map: &MapData, det: &Detection) -> Arc<crate::image::HdrImage> {
    Arc::new(det.residual(&map.image))
}

/// Write the extraction of `map` into `dir` ([`lights::write_extraction`]).
pub fn export(map: &MapData, det: &Detection, dir: &Path) -> Result<Vec<PathBuf>, JobError> {
    let source = map.path.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| map.name.clone());
    lights::write_extraction(dir, &map.image, det, &source).map_err(|e| JobError::Failed(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn light_at(direction: Vec3, diameter: f64) -> Light {
        let d = direction.normalize().as_dvec3();
        Light {
            direction: d.to_array(),
            elevation_deg: 0.0,
            azimuth_deg: 0.0,
            solid_angle_sr: 0.0,
            angular_diameter_deg: diameter,
            texels: 1,
            peak_luminance: 1.0,
            mean_radiance: [1.0; 3],
            background_luminance: 0.0,
            background_radiance: [0.0; 3],
            power: 1.0,
            power_share: 0.5,
            irradiance_share: 0.5,
            color: [1.0; 3],
            cct_kelvin: None,
            duv: None,
            clipped: true,
            clip_value: Some(1.0),
            clipped_fraction: 1.0,
        }
    }

    #[test]
    fn outlines_are_circles_of_the_light_size_split_at_seams() {
        // A 10-degree light straddling the equirect seam (-X) is two pieces, each on the
        // circle.
        let l = light_at(Vec3::NEG_X, 10.0);
        let lines = outline_flat(&l, Layout::Equirect);
        assert_eq!(lines.len(), 2, "split at the seam: {}", lines.len());
        for p in lines.iter().flatten() {
            let d = Layout::Equirect.uv_to_dir(*p).unwrap();
            let angle = d.dot(Vec3::NEG_X).clamp(-1.0, 1.0).acos().to_degrees();
            assert!((angle - 5.0).abs() < 0.05, "{angle}");
        }
        // Straight ahead in the perspective view: a circle about the centre of radius
        // tan(5 deg) / tan(fov / 2).
        let cam = LookAround::default();
        let ahead = cam.basis().0;
        let lines = outline_perspective(&light_at(ahead, 10.0), &cam, 1.0);
        assert_eq!(lines.len(), 1);
        let want = 5f32.to_radians().tan() / (cam.fov_deg.to_radians() * 0.5).tan();
        for p in &lines[0] {
            assert!((p.length() / want - 1.0).abs() < 0.01);
        }
        // Behind the camera: nothing.
        assert!(outline_perspective(&light_at(-ahead, 10.0), &cam, 1.0).is_empty());
        // project inverts LookAround::dir.
        let d = cam.dir(0.3, -0.4, 1.5);
        let p = cam.project(d, 1.5).unwrap();
        assert!((p - Vec2::new(0.3, -0.4)).length() < 1e-4);
        assert!(label(0, &l).contains("clipped"));
    }
}
