//! The camera renders what the shared camera model says a known pose sees.

use egodrive_shared::dims::{IMAGE_HEIGHT, IMAGE_WIDTH};
use egodrive_shared::{CameraModel, Class};
use egodrive_sim::camera::{Camera, ClassFrame, TaggedSolid};
use egodrive_sim::geometry::Solid;
use egodrive_sim::track::Track;
use egodrive_sim::{Pose, TrackLayout};

/// The car on the bottom straight, middle lane, heading along the track.
fn straight_pose(track: &Track) -> Pose {
    track.pose(100.0, 0.0)
}

fn render(solids: &[TaggedSolid]) -> (ClassFrame, CameraModel) {
    let track = Track::new(TrackLayout::default());
    let model = CameraModel::default();
    let sut = Camera::new(model);
    let mut frame = ClassFrame::default();
    sut.render(&straight_pose(&track), &track, solids, &mut frame, &mut Vec::new());
    (frame, model)
}

#[test]
fn the_horizon_splits_sky_from_ground_where_the_model_puts_it() {
    let (frame, model) = render(&[]);
    let horizon = model.horizon_row();
    for row in 0..IMAGE_HEIGHT {
        for col in 0..IMAGE_WIDTH {
            let c = frame.at(row, col);
            if (row as f32 + 1.0) < horizon {
                assert_eq!(c, Class::Sky, "({row},{col}) above the horizon {horizon}");
            } else if row as f32 > horizon + 1.0 {
                assert_ne!(c, Class::Sky, "({row},{col}) below the horizon {horizon}");
            }
        }
    }
}

#[test]
fn the_road_lies_ahead_with_shoulders_and_terrain_beside_it() {
    let (frame, model) = render(&[]);
    let (mut roads, mut shoulders, mut terrains) = (0usize, 0usize, 0usize);
    for row in 0..IMAGE_HEIGHT {
        for col in 0..IMAGE_WIDTH {
            let Some((x, y)) = model.ground_at_pixel(row, col) else { continue };
            if x > 40.0 {
                continue;
            }
            // On the straight the ego y is the track offset.
            let expected = match y.abs() {
                a if a < 1.2 => Some(Class::Road),
                a if a > 5.9 && a < 7.2 => Some(Class::Shoulder),
                a if a > 8.5 => Some(Class::Terrain),
                _ => None,
            };
            if let Some(class) = expected {
                assert_eq!(frame.at(row, col), class, "pixel ({row},{col}) sees ground at ({x:.1},{y:.1})");
                match class {
                    Class::Road => roads += 1,
                    Class::Shoulder => shoulders += 1,
                    _ => terrains += 1,
                }
            }
        }
    }
    assert!(roads > 100 && shoulders > 20 && terrains > 20, "checked {roads} {shoulders} {terrains}");
    // The bottom centre pixel is road.
    assert_eq!(frame.at(IMAGE_HEIGHT - 1, IMAGE_WIDTH / 2), Class::Road);
}

#[test]
fn a_car_ahead_shows_in_the_columns_its_width_projects_to() {
    let track = Track::new(TrackLayout::default());
    let ego = straight_pose(&track);
    let car_at = |x: f32, y: f32| {
        let (wx, wy) = ego.to_world(x, y);
        TaggedSolid {
            solid: Solid::Box {
                centre: Pose { x: wx, y: wy, yaw: ego.yaw },
                half_length: 2.25,
                half_width: 0.9,
                height: 1.5,
            },
            class: Class::Car,
        }
    };
    let (frame, model) = render(&[car_at(20.0, 0.0)]);
    // Its rear face, 17.75 m ahead of the rear axle, spans y ∈ [−0.9, 0.9].
    let left = model.project(17.75, 0.9, 0.5).unwrap().col;
    let right = model.project(17.75, -0.9, 0.5).unwrap().col;
    let row = model.project(17.75, 0.0, 0.5).unwrap().row as usize;
    for col in 0..IMAGE_WIDTH {
        let c = col as f32 + 0.5;
        if c > left + 0.5 && c < right - 0.5 {
            assert_eq!(frame.at(row, col), Class::Car, "col {col} inside [{left}, {right}]");
        } else if c < left - 1.0 || c > right + 1.0 {
            assert_ne!(frame.at(row, col), Class::Car, "col {col} outside [{left}, {right}]");
        }
    }
    // 84 px over 90°: the 1.8 m × 1.5 m rear face 16.75 m from the lens covers about 4.5 × 3.8 px.
    assert!(frame.count(Class::Car) >= 12, "car pixels {}", frame.count(Class::Car));
    // The same car in the left lane shows left of the centre only.
    let (frame, _) = render(&[car_at(20.0, 3.5)]);
    let cols: Vec<usize> =
        (0..IMAGE_WIDTH).filter(|c| (0..IMAGE_HEIGHT).any(|r| frame.at(r, *c) == Class::Car)).collect();
    assert!(!cols.is_empty() && cols.iter().all(|c| *c < IMAGE_WIDTH / 2), "{cols:?}");
    // A car behind the camera is not seen.
    let (frame, _) = render(&[car_at(-10.0, 0.0)]);
    assert_eq!(frame.count(Class::Car), 0);
}

#[test]
fn a_cone_hides_the_road_behind_it_but_not_the_sky_above() {
    let track = Track::new(TrackLayout::default());
    let ego = straight_pose(&track);
    let (wx, wy) = ego.to_world(8.0, 0.0);
    let cone = TaggedSolid { solid: Solid::Cylinder { x: wx, y: wy, radius: 0.25, height: 0.75 }, class: Class::Cone };
    let (frame, model) = render(&[cone]);
    let base = model.project(8.0 - 0.25, 0.0, 0.1).unwrap();
    assert_eq!(frame.at(base.row as usize, base.col as usize), Class::Cone);
    let above = model.project(8.0, 0.0, 1.5).unwrap();
    assert_ne!(frame.at(above.row as usize, above.col as usize), Class::Cone);
}

/// Renders `solids` from the straight pose with `n`×`n` sub-samples per pixel.
fn render_supersampled(solids: &[TaggedSolid], n: u32) -> ClassFrame {
    let track = Track::new(TrackLayout::default());
    let sut = Camera::new(CameraModel::default()).with_supersampling(n);
    assert_eq!(sut.supersampling(), n.max(1));
    let mut frame = ClassFrame::default();
    sut.render(&straight_pose(&track), &track, solids, &mut frame, &mut Vec::new());
    frame
}

#[test]
fn supersampling_shows_a_cone_that_falls_between_pixel_centres() {
    let track = Track::new(TrackLayout::default());
    let ego = straight_pose(&track);
    // Dead ahead, 24 m from the lens: 0.5 m wide is 0.88 px, centred on the boundary
    // between the two middle columns, so neither column's centre ray meets it.
    let lens = CameraModel::default().forward_offset;
    let (wx, wy) = ego.to_world(lens + 24.0, 0.0);
    let cone = TaggedSolid { solid: Solid::Cylinder { x: wx, y: wy, radius: 0.25, height: 0.75 }, class: Class::Cone };
    assert_eq!(render_supersampled(&[cone], 1).count(Class::Cone), 0);
    let frame = render_supersampled(&[cone], 2);
    let seen: Vec<(usize, usize)> = (0..IMAGE_HEIGHT * IMAGE_WIDTH)
        .filter(|k| frame.classes[*k] == Class::Cone)
        .map(|k| (k / IMAGE_WIDTH, k % IMAGE_WIDTH))
        .collect();
    // Both middle columns, and only where the cone projects.
    assert!(seen.iter().any(|p| p.1 == IMAGE_WIDTH / 2 - 1) && seen.iter().any(|p| p.1 == IMAGE_WIDTH / 2), "{seen:?}");
    let model = CameraModel::default();
    let (top, bottom) =
        (model.project(lens + 24.0, 0.0, 0.75).unwrap(), model.project(lens + 23.75, 0.0, 0.0).unwrap());
    for (row, col) in &seen {
        assert!(col.abs_diff(IMAGE_WIDTH / 2) <= 1, "col {col}");
        assert!(*row as f32 >= top.row.floor() - 1.0 && *row as f32 <= bottom.row.ceil(), "row {row}");
    }
}

#[test]
fn supersampling_only_adds_obstacle_pixels_and_keeps_the_ground() {
    let track = Track::new(TrackLayout::default());
    let ego = straight_pose(&track);
    let solids: Vec<TaggedSolid> = [(12.0, 0.0), (30.0, 3.5), (45.0, -3.5), (70.0, 1.0)]
        .iter()
        .enumerate()
        .map(|(k, (x, y))| {
            let (wx, wy) = ego.to_world(*x, *y);
            let solid = if k % 2 == 0 {
                Solid::Cylinder { x: wx, y: wy, radius: 0.25, height: 0.75 }
            } else {
                Solid::Box {
                    centre: Pose { x: wx, y: wy, yaw: ego.yaw },
                    half_length: 2.2,
                    half_width: 0.9,
                    height: 1.5,
                }
            };
            TaggedSolid { solid, class: if k % 2 == 0 { Class::Cone } else { Class::Car } }
        })
        .collect();
    let (centre, fine) = (render_supersampled(&solids, 1), render_supersampled(&solids, 2));
    let mut added = 0;
    for (a, b) in centre.classes.iter().zip(&fine.classes) {
        if a.is_obstacle() {
            assert!(b.is_obstacle(), "an obstacle pixel of the centre-ray image is kept");
        } else if a != b {
            assert!(b.is_obstacle(), "only obstacles are added: {a:?} became {b:?}");
            added += 1;
        }
    }
    assert!(added > 0, "the sub-samples reach past the centre rays at the edges");
}
