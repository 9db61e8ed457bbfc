//! The viewer: draws a frame for people (a zoomed top-down view around one agent with its
//! planned trajectory, its camera image enlarged beside it, an overview of the whole track,
//! and a status bar) into an indexed-colour [`Canvas`]. It only reads the world; the camera
//! is not involved (the picture shows the observation the agent actually got).
//!
//! Legend: surfaces, obstacles and other cars in the camera palette; the focused car in
//! yellow, its last trajectory cyan when accepted and red when rejected, the controller's
//! running plan in white. Status bar: speed (green, full width = 25 m/s), verdict square
//! (cyan/red), lap progress (white).

use egodrive_shared::dims::{IMAGE_HEIGHT, IMAGE_WIDTH};
use egodrive_shared::palette::CLASS_COUNT;
use egodrive_shared::{Class, SegmentationImage};

use crate::geometry::Solid;
use crate::track::{Pose, Track};
use crate::world::World;

/// Palette index of black.
pub const BLACK: u8 = CLASS_COUNT as u8;
/// Palette index of white.
pub const WHITE: u8 = BLACK + 1;
/// Palette index of the focused car.
pub const EGO: u8 = BLACK + 2;
/// Palette index of an accepted trajectory.
pub const ACCEPTED: u8 = BLACK + 3;
/// Palette index of a rejected trajectory.
pub const REJECTED: u8 = BLACK + 4;
/// Palette index of panel backgrounds.
pub const PANEL: u8 = BLACK + 5;
/// Palette index of the speed bar.
pub const GREEN: u8 = BLACK + 6;

/// The RGB palette of every canvas: the classes by index, then the drawing colours.
pub fn palette() -> Vec<[u8; 3]> {
    let mut p: Vec<[u8; 3]> = Class::ALL.iter().map(|c| c.color()).collect();
    p.extend([[0, 0, 0], [255, 255, 255], [255, 220, 0], [0, 255, 255], [255, 0, 0], [40, 40, 40], [0, 200, 0]]);
    p
}

/// An indexed-colour picture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Canvas {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// Palette index per pixel, row-major.
    pub pixels: Vec<u8>,
    /// Drawing is limited to this rectangle (x0, y0, x1, y1), half-open.
    clip: (i64, i64, i64, i64),
}

impl Canvas {
    /// A canvas filled with `colour`.
    pub fn new(width: usize, height: usize, colour: u8) -> Self {
        Self { width, height, pixels: vec![colour; width * height], clip: (0, 0, width as i64, height as i64) }
    }

    /// Limits drawing to the rectangle at (`x`, `y`) of `w`×`h` (clipped to the canvas).
    pub fn set_clip(&mut self, x: i64, y: i64, w: i64, h: i64) {
        self.clip = (x.max(0), y.max(0), (x + w).min(self.width as i64), (y + h).min(self.height as i64));
    }

    /// Lets drawing reach the whole canvas again.
    pub fn clear_clip(&mut self) {
        self.clip = (0, 0, self.width as i64, self.height as i64);
    }

    /// Sets one pixel (ignored outside).
    pub fn set(&mut self, x: i64, y: i64, colour: u8) {
        let (x0, y0, x1, y1) = self.clip;
        if x >= x0
            && y >= y0
            && x < x1
            && y < y1
            && let Some(p) = self.pixels.get_mut(y as usize * self.width + x as usize)
        {
            *p = colour;
        }
    }

    /// Fills an axis-aligned rectangle.
    pub fn rect(&mut self, x: i64, y: i64, w: i64, h: i64, colour: u8) {
        for yy in y..y + h {
            for xx in x..x + w {
                self.set(xx, yy, colour);
            }
        }
    }

    /// Draws a line `thickness` px wide.
    pub fn line(&mut self, a: (f32, f32), b: (f32, f32), thickness: i64, colour: u8) {
        let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 4096);
        for i in 0..=steps {
            let u = i as f32 / steps as f32;
            let (x, y) = (a.0 + u * (b.0 - a.0), a.1 + u * (b.1 - a.1));
            let h = thickness / 2;
            self.rect(x.round() as i64 - h, y.round() as i64 - h, thickness, thickness, colour);
        }
    }

    /// Fills a convex polygon.
    pub fn polygon(&mut self, points: &[(f32, f32)], colour: u8) {
        if points.len() < 3 {
            return;
        }
        let (y0, y1) = points.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
        if !(y1 - y0 < 4096.0) {
            return;
        }
        for y in y0.floor() as i64..=y1.ceil() as i64 {
            let yc = y as f32 + 0.5;
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for k in 0..points.len() {
                let (a, b) = (points[k], points[(k + 1) % points.len()]);
                if (a.1 <= yc && b.1 > yc) || (b.1 <= yc && a.1 > yc) {
                    let x = a.0 + (yc - a.1) / (b.1 - a.1) * (b.0 - a.0);
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
            if lo <= hi {
                for x in lo.round() as i64..=hi.round() as i64 {
                    self.set(x, y, colour);
                }
            }
        }
    }

    /// Copies a segmentation image in, each pixel `scale`×`scale`.
    pub fn image(&mut self, image: &SegmentationImage, x: i64, y: i64, scale: i64) {
        for row in 0..IMAGE_HEIGHT {
            for col in 0..IMAGE_WIDTH {
                let colour = image.class(row, col).map(|c| c as u8).unwrap_or(BLACK);
                self.rect(x + col as i64 * scale, y + row as i64 * scale, scale, scale, colour);
            }
        }
    }
}

/// A map projection: world → screen.
#[derive(Debug, Clone, Copy, PartialEq)]
struct View {
    centre: Pose,
    scale: f32,
    origin: (f32, f32),
}

impl View {
    fn screen_of(&self, x: f32, y: f32) -> (f32, f32) {
        let (fwd, left) = self.centre.to_local(x, y);
        (self.origin.0 - left * self.scale, self.origin.1 - fwd * self.scale)
    }

    fn world_of(&self, sx: f32, sy: f32) -> (f32, f32) {
        let left = (self.origin.0 - sx) / self.scale;
        let fwd = (self.origin.1 - sy) / self.scale;
        self.centre.to_world(fwd, left)
    }
}

/// Width of a viewer frame, px.
pub const FRAME_WIDTH: usize = 672;
/// Height of a viewer frame, px.
pub const FRAME_HEIGHT: usize = 336 + 300 + 24;
const PANEL_SIDE: usize = 336;

fn draw_ground(canvas: &mut Canvas, track: &Track, view: &View, area: (usize, usize, usize, usize)) {
    let (x0, y0, w, h) = area;
    let footprint = 1.0 / view.scale;
    for sy in y0..y0 + h {
        for sx in x0..x0 + w {
            let (wx, wy) = view.world_of(sx as f32 + 0.5, sy as f32 + 0.5);
            let class = track.surface(track.project(wx, wy), footprint);
            canvas.set(sx as i64, sy as i64, class as u8);
        }
    }
}

fn draw_solid(canvas: &mut Canvas, view: &View, solid: &Solid, colour: u8, min_px: f32) {
    let corners: Vec<(f32, f32)> = solid.corners().iter().map(|(x, y)| view.screen_of(*x, *y)).collect();
    let (cx, cy) = solid.centre();
    let c = view.screen_of(cx, cy);
    canvas.polygon(&corners, colour);
    if min_px > 0.0 {
        let h = (min_px * 0.5) as i64;
        canvas.rect(c.0 as i64 - h, c.1 as i64 - h, 2 * h + 1, 2 * h + 1, colour);
    }
}

/// Draws the viewer frame for agent `focus`, whose observation image is `image`.
pub fn draw_frame(world: &World, focus: usize, image: &SegmentationImage) -> Canvas {
    let mut canvas = Canvas::new(FRAME_WIDTH, FRAME_HEIGHT, PANEL);
    let track = world.track();
    let params = &world.config().vehicle;
    let Some(me) = world.agents().get(focus) else { return canvas };

    // Zoomed view, heading up, 0.25 m/px, the car in the lower part.
    let local =
        View { centre: me.vehicle.pose, scale: 4.0, origin: (PANEL_SIDE as f32 * 0.5, PANEL_SIDE as f32 * 0.78) };
    draw_ground(&mut canvas, track, &local, (0, 0, PANEL_SIDE, PANEL_SIDE));
    // Overview, north up, the whole oval.
    let over_top = PANEL_SIDE;
    let lap_w = track.layout().straight_length + 2.0 * (track.layout().turn_radius + 12.0);
    let scale = (FRAME_WIDTH as f32 - 8.0) / lap_w;
    let overview = View {
        centre: Pose { x: 0.0, y: 0.0, yaw: core::f32::consts::FRAC_PI_2 },
        scale,
        origin: (FRAME_WIDTH as f32 * 0.5, over_top as f32 + 150.0),
    };
    draw_ground(&mut canvas, track, &overview, (0, over_top, FRAME_WIDTH, 300));

    let side = PANEL_SIDE as i64;
    let bodies: Vec<_> = world.agents().iter().map(|a| a.vehicle.body(params)).collect();
    canvas.set_clip(0, over_top as i64, FRAME_WIDTH as i64, 300);
    for ob in world.obstacles().iter().filter(|o| o.active) {
        draw_solid(&mut canvas, &overview, &ob.solid(track), ob.kind.class() as u8, 3.0);
    }
    for (j, body) in bodies.iter().enumerate() {
        let (colour, size) = if j == focus { (EGO, 7.0) } else { (Class::Car as u8, 5.0) };
        draw_solid(&mut canvas, &overview, body, colour, size);
    }
    canvas.set_clip(0, 0, side, side);
    for ob in world.obstacles().iter().filter(|o| o.active) {
        draw_solid(&mut canvas, &local, &ob.solid(track), ob.kind.class() as u8, 0.0);
    }
    for (j, body) in bodies.iter().enumerate() {
        draw_solid(&mut canvas, &local, body, if j == focus { EGO } else { Class::Car as u8 }, 0.0);
    }
    // Running plan (white), last offered trajectory (cyan accepted / red rejected).
    if let Some(plan) = me.controller.plan() {
        for w in plan.points.windows(2) {
            canvas.line(local.screen_of(w[0].x, w[0].y), local.screen_of(w[1].x, w[1].y), 1, WHITE);
        }
    }
    if let Some((points, accepted)) = &me.last_offer {
        let colour = if *accepted { ACCEPTED } else { REJECTED };
        for w in points.windows(2) {
            canvas.line(local.screen_of(w[0].0, w[0].1), local.screen_of(w[1].0, w[1].1), 2, colour);
        }
        for p in points.iter().step_by(2) {
            let (x, y) = local.screen_of(p.0, p.1);
            canvas.rect(x as i64 - 2, y as i64 - 2, 5, 5, colour);
        }
    }
    canvas.clear_clip();
    canvas.rect(0, PANEL_SIDE as i64 - 2, FRAME_WIDTH as i64, 2, BLACK);
    canvas.rect(PANEL_SIDE as i64 - 1, 0, 2, PANEL_SIDE as i64, BLACK);
    canvas.image(image, PANEL_SIDE as i64, 0, (PANEL_SIDE / IMAGE_WIDTH) as i64);

    // Status bar.
    let bar_y = (PANEL_SIDE + 300) as i64;
    canvas.rect(0, bar_y, FRAME_WIDTH as i64, 24, BLACK);
    let speed_px = (me.vehicle.speed / 25.0 * 300.0).clamp(0.0, 300.0) as i64;
    canvas.rect(4, bar_y + 4, speed_px, 16, GREEN);
    let verdict = match me.last_offer {
        Some((_, true)) => ACCEPTED,
        Some((_, false)) => REJECTED,
        None => PANEL,
    };
    canvas.rect(316, bar_y + 4, 16, 16, verdict);
    let lap = (me.episode.progress.max(0.0) / track.lap_length()).fract();
    canvas.rect(344, bar_y + 4, (lap * 324.0) as i64, 16, WHITE);
    canvas
}
