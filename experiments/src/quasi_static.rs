//! The quasi-static world the experiments ran in before the rigid-body engine: boxes on a table or
//! the floor, a flat pusher at the tool point. It is kept as the engine's oracle
//! (`experiments/tests/oracle.rs`: a straight centred push moves a box alike in both) and as the
//! peer of the world bench (`cargo bench -p smart5-bench --bench world`); no experiment runs in it.
//!
//! Place in the data flow: none of the product's; a test's and a bench's. Each step the tool point
//! moves the pusher; the world answers with the contact force.
//!
//! # The model: quasi-static pusher-slider, top-down
//!
//! Pushing a box across a table at robot speeds (well under 1 m/s) is dominated by Coulomb friction
//! at the support, not by inertia, so the classic *quasi-static pusher-slider* model applies (Mason
//! 1986; Lynch, Maekawa & Tanie 1992; Hogan & Rodriguez 2016). It is written here rather than taken
//! from a rigid-body engine (rapier, parry) because it has the one behaviour that matters — a box
//! that slides, turns or sticks depending on where and how it is pushed — in 300 lines, exactly
//! reproducible, with no stiff contact tuning, and it steps 10^6 times a second:
//!
//! - Each box is a square of edge `size` on its support, with uniform pressure. Its *limit surface*
//!   (the friction wrenches the support can give) is approximated by an ellipsoid: a push force `f`
//!   at contact point `r` makes the box move with twist `(v, w) ~ (f, (r x f) / c^2)`, where
//!   `c = m_max / f_max = 0.383 size` for a uniformly pressed square.
//! - The tool touches a box at one effective point (the centroid of the tool's points inside it).
//!   If the pusher's motion there lies inside the *motion cone* (the twists of the contact's friction
//!   cone, `mu_tool`), the contact sticks and the box follows the pusher; outside it, the pusher slides
//!   along the face and the box moves along the cone's edge.
//! - Each step removes the tool's penetration that way (a few iterations, so a corner contact turns
//!   the box until the plate lies flush).
//! - The contact force has the magnitude that puts the wrench on the limit surface: `mu m g` for a
//!   pure translation. It loads the drive.
//! - A box the tool leaves keeps its speed and slows at `mu g` (its turn likewise), so a box let go
//!   fast slides on; a box pushed slowly stops with the pusher.
//! - A box standing on another rides along with it (static friction between boxes holds at these
//!   accelerations); a box pushed so far that its centre leaves its support's top falls to the floor,
//!   and a box whose centre leaves the table falls off it.
//!
//! Not modelled: boxes pushing each other, the arm's links touching boxes (only the tool does), box
//! tipping under a high push.

use nalgebra::{Rotation2, Vector2, Vector3};

/// Gravity, m/s^2.
pub const GRAVITY: f64 = 9.81;
/// Limit-surface radius of a uniformly pressed square, as a fraction of its edge (the mean distance
/// from the centre over the square).
pub const SQUARE_LS: f64 = 0.3826;

/// One box.
#[derive(Clone, Debug, PartialEq)]
pub struct Block {
    /// Edge, m.
    pub size: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Centre, top-down (X, Y), m.
    pub pos: Vector2<f64>,
    /// Yaw, rad.
    pub yaw: f64,
    /// Bottom face height, m.
    pub z0: f64,
    /// The box it stands on (index), if any.
    pub on: Option<usize>,
    /// Where it started: centre, yaw, bottom height.
    pub start: (Vector2<f64>, f64, f64),
    /// It fell: off the table or off its support.
    pub fell: bool,
    /// Velocity (vx, vy, yaw rate), m/s and rad/s.
    vel: Vector3<f64>,
}

impl Block {
    /// A box of edge `size` and mass `mass` with its centre at `pos`, turned by `yaw`, standing at
    /// height `z0` (on `on`, if it stands on another box).
    pub fn new(
        size: f64,
        mass: f64,
        pos: Vector2<f64>,
        yaw: f64,
        z0: f64,
        on: Option<usize>,
    ) -> Self {
        Self {
            size,
            mass,
            pos,
            yaw,
            z0,
            on,
            start: (pos, yaw, z0),
            fell: false,
            vel: Vector3::zeros(),
        }
    }
    /// How far its centre moved from the start, top-down, m.
    pub fn moved(&self) -> f64 {
        (self.pos - self.start.0).norm()
    }
    /// Its displacement from the start (X, Y), m.
    pub fn displacement(&self) -> Vector2<f64> {
        self.pos - self.start.0
    }
    /// How far it turned, rad (wrapped to +-pi).
    pub fn turned(&self) -> f64 {
        let d = self.yaw - self.start.1;
        d.sin().atan2(d.cos())
    }
    /// Its four corners, top-down.
    pub fn corners(&self) -> [Vector2<f64>; 4] {
        let r = Rotation2::new(self.yaw);
        let h = self.size / 2.0;
        [(-h, -h), (h, -h), (h, h), (-h, h)].map(|(x, y)| self.pos + r * Vector2::new(x, y))
    }
}

/// A rectangular table top.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table {
    /// Height of the top, m.
    pub z: f64,
    /// Corner with the smallest X and Y, m.
    pub min: Vector2<f64>,
    /// Corner with the largest X and Y, m.
    pub max: Vector2<f64>,
}

/// The tool on the flange: a flat plate facing away from the robot's base.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tool {
    /// Plate width, m.
    pub width: f64,
    /// Half the plate's thickness, m (its edge is round).
    pub radius: f64,
    /// Plate height, m (centred on the flange).
    pub height: f64,
}

impl Default for Tool {
    fn default() -> Self {
        Self {
            width: 0.10,
            radius: 0.01,
            height: 0.06,
        }
    }
}

/// Points along the plate at which contact is checked.
const TOOL_POINTS: usize = 9;
/// Time constant of the velocity a pushed box keeps when let go, s.
const VELOCITY_FILTER: f64 = 0.01;
/// Penetration iterations per step.
const ITERATIONS: usize = 4;

/// Boxes, a table, a tool.
#[derive(Clone, Debug)]
pub struct World {
    /// The boxes.
    pub blocks: Vec<Block>,
    /// A table (the push), or none (boxes stand on the floor at Z = 0).
    pub table: Option<Table>,
    /// Coulomb friction between a box and what it stands on.
    pub mu_support: f64,
    /// Coulomb friction between the tool and a box.
    pub mu_tool: f64,
    /// The tool.
    pub tool: Tool,
    last: Option<Vector2<f64>>,
    /// Steps in which the tool touched a box.
    pub contact_steps: u64,
    /// Largest contact force seen, N.
    pub max_force: f64,
    pushed: Vec<Option<Vector3<f64>>>,
    forces: Vec<Vector2<f64>>,
}

/// One effective contact: block, point on its face (world), normal into the box, depth.
struct Contact {
    block: usize,
    point: Vector2<f64>,
    normal: Vector2<f64>,
    depth: f64,
}

fn perp(v: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.y, v.x)
}

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

impl World {
    /// A world of `blocks` (and a table), friction `mu_support` at the boxes' supports and `mu_tool`
    /// at the tool, the default tool.
    pub fn new(blocks: Vec<Block>, table: Option<Table>, mu_support: f64, mu_tool: f64) -> Self {
        Self {
            blocks,
            table,
            mu_support,
            mu_tool,
            tool: Tool::default(),
            last: None,
            contact_steps: 0,
            max_force: 0.0,
            pushed: Vec::new(),
            forces: Vec::new(),
        }
    }

    /// Mass standing on `i` (itself included), kg.
    fn stack_mass(&self, i: usize) -> f64 {
        self.blocks[i].mass
            + (0..self.blocks.len())
                .filter(|&k| self.rests_on(k, i))
                .map(|k| self.blocks[k].mass)
                .sum::<f64>()
    }

    /// Whether `k` stands (directly or not) on `i`.
    fn rests_on(&self, k: usize, i: usize) -> bool {
        let mut at = self.blocks[k].on;
        let mut hops = 0;
        while let Some(s) = at {
            if s == i {
                return true;
            }
            at = self.blocks[s].on;
            hops += 1;
            if hops > self.blocks.len() {
                return false;
            }
        }
        false
    }

    /// Move box `i` by `d` and turn it by `w` about its centre; what stands on it moves with it.
    fn move_block(&mut self, i: usize, d: Vector2<f64>, w: f64) {
        let c = self.blocks[i].pos;
        let r = Rotation2::new(w);
        for k in 0..self.blocks.len() {
            if k == i || self.rests_on(k, i) {
                let b = &mut self.blocks[k];
                b.pos = c + d + r * (b.pos - c);
                b.yaw += w;
            }
        }
    }

    /// The deepest contact of the tool (plate centred at `p`, facing `facing`), combining the tool's
    /// points inside the same box.
    fn contact(&self, p: &Vector3<f64>, facing: Vector2<f64>) -> Option<Contact> {
        let t = &self.tool;
        let (zlo, zhi) = (p.z - t.height / 2.0, p.z + t.height / 2.0);
        let side = perp(facing);
        let mut best: Option<Contact> = None;
        for (i, b) in self.blocks.iter().enumerate() {
            if b.fell || zhi < b.z0 || zlo > b.z0 + b.size {
                continue;
            }
            let inv = Rotation2::new(-b.yaw);
            let rot = Rotation2::new(b.yaw);
            let h = b.size / 2.0;
            let (mut n, mut sum_p, mut sum_n, mut depth) =
                (0, Vector2::zeros(), Vector2::zeros(), 0.0f64);
            for s in 0..TOOL_POINTS {
                let u = s as f64 / (TOOL_POINTS - 1) as f64 - 0.5;
                let q = Vector2::new(p.x, p.y) + side * (u * t.width);
                let l = inv * (q - b.pos);
                let (face, n_out, d) = if l.x.abs() <= h && l.y.abs() <= h {
                    // inside: out through the nearest face
                    let (dx, dy) = (h - l.x.abs(), h - l.y.abs());
                    if dx < dy {
                        let sx = l.x.signum();
                        (
                            Vector2::new(sx * h, l.y),
                            Vector2::new(sx, 0.0),
                            dx + t.radius,
                        )
                    } else {
                        let sy = l.y.signum();
                        (
                            Vector2::new(l.x, sy * h),
                            Vector2::new(0.0, sy),
                            dy + t.radius,
                        )
                    }
                } else {
                    let c = Vector2::new(l.x.clamp(-h, h), l.y.clamp(-h, h));
                    let diff = l - c;
                    let dist = diff.norm();
                    if dist >= t.radius {
                        continue;
                    }
                    (c, diff / dist, t.radius - dist)
                };
                n += 1;
                sum_p += rot * face + b.pos;
                sum_n -= rot * n_out;
                depth = depth.max(d);
            }
            if n > 0 && sum_n.norm() > 1e-12 && best.as_ref().is_none_or(|c| depth > c.depth) {
                best = Some(Contact {
                    block: i,
                    point: sum_p / f64::from(n),
                    normal: sum_n.normalize(),
                    depth,
                });
            }
        }
        best
    }

    /// Advance one step of `dt` seconds with the flange at `p` (world, m). Returns the force the
    /// boxes put on the tool (world, N; Z is 0).
    pub fn step(&mut self, p: Vector3<f64>, dt: f64) -> Vector3<f64> {
        let xy = Vector2::new(p.x, p.y);
        let facing = if xy.norm() > 1e-9 {
            xy.normalize()
        } else {
            Vector2::x()
        };
        let tool_move = self.last.map_or(Vector2::zeros(), |l| xy - l);
        self.last = Some(xy);
        // per box this step: its push (displacement, turn) and force; buffers kept between steps
        let n = self.blocks.len();
        let mut pushed = std::mem::take(&mut self.pushed);
        pushed.clear();
        pushed.resize(n, None);
        let mut forces = std::mem::take(&mut self.forces);
        forces.clear();
        forces.resize(n, Vector2::zeros());
        for iter in 0..ITERATIONS {
            let Some(c) = self.contact(&p, facing) else {
                break;
            };
            if c.depth <= 1e-9 {
                break;
            }
            let i = c.block;
            let t = perp(c.normal);
            // the pusher's motion at the contact: out of the box, and (once) along the face
            let mut u = c.normal * c.depth;
            if iter == 0 || pushed[i].is_none() {
                u += t * tool_move.dot(&t);
            }
            let b = &self.blocks[i];
            let cls = SQUARE_LS * b.size;
            let c2 = cls * cls;
            let r = c.point - b.pos;
            // contact-point velocity per unit force: M f
            let m = |f: Vector2<f64>| {
                let w = cross(r, f) / c2;
                f + perp(r) * w
            };
            let det = (1.0 + r.y * r.y / c2) * (1.0 + r.x * r.x / c2) - (r.x * r.y / c2).powi(2);
            let mut f = Vector2::new(
                ((1.0 + r.x * r.x / c2) * u.x + (r.x * r.y / c2) * u.y) / det,
                ((r.x * r.y / c2) * u.x + (1.0 + r.y * r.y / c2) * u.y) / det,
            );
            let (fn_, ft) = (f.dot(&c.normal), f.dot(&t));
            if fn_ <= 0.0 {
                break;
            }
            if ft.abs() > self.mu_tool * fn_ {
                // sliding: the force on the friction cone's edge, scaled to remove the penetration
                let edge = c.normal + t * (ft.signum() * self.mu_tool);
                let k = u.dot(&c.normal) / m(edge).dot(&c.normal);
                f = edge * k;
            }
            let w = cross(r, f) / c2;
            self.move_block(i, f, w);
            let acc = pushed[i].get_or_insert(Vector3::zeros());
            *acc += Vector3::new(f.x, f.y, w);
            // the force that puts (f, r x f) on the limit surface
            let f_max = self.mu_support * self.stack_mass(i) * GRAVITY;
            let s = (f.norm_squared() + (cross(r, f) / cls).powi(2)).sqrt();
            if s > 1e-15 {
                forces[i] = f * (f_max / s);
            }
        }
        let mut total = Vector2::zeros();
        for (i, p) in pushed.iter().enumerate() {
            match p {
                Some(d) => {
                    // the velocity it keeps when let go: the push's, smoothed over VELOCITY_FILTER
                    // (a step's own displacement also carries the penetration corrections)
                    let a = (dt / VELOCITY_FILTER).min(1.0);
                    let v = &mut self.blocks[i].vel;
                    *v += (d / dt - *v) * a;
                    total -= forces[i];
                }
                None => self.slide(i, dt),
            }
        }
        if pushed.iter().any(Option::is_some) {
            self.contact_steps += 1;
        }
        self.pushed = pushed;
        self.forces = forces;
        self.settle();
        let f = Vector3::new(total.x, total.y, 0.0);
        self.max_force = self.max_force.max(f.norm());
        f
    }

    /// A box the tool does not touch: it slides on, slowing at `mu g`.
    fn slide(&mut self, i: usize, dt: f64) {
        let b = &self.blocks[i];
        if b.vel == Vector3::zeros() || b.on.is_some_and(|s| self.blocks[s].vel != Vector3::zeros())
        {
            // at rest, or carried by the box under it
            return;
        }
        let decel = self.mu_support * GRAVITY * dt;
        let v = Vector2::new(b.vel.x, b.vel.y);
        let speed = v.norm();
        let v = if speed > decel {
            v * (1.0 - decel / speed)
        } else {
            Vector2::zeros()
        };
        let cls = SQUARE_LS * b.size;
        let w = b.vel.z;
        let w = if w.abs() > decel / cls {
            w - w.signum() * decel / cls
        } else {
            0.0
        };
        self.blocks[i].vel = Vector3::new(v.x, v.y, w);
        self.move_block(i, v * dt, w * dt);
    }

    /// Boxes whose centre left their support fall.
    fn settle(&mut self) {
        for i in 0..self.blocks.len() {
            let b = &self.blocks[i];
            if b.fell {
                continue;
            }
            let off = match (b.on, &self.table) {
                (Some(s), _) => {
                    let sb = &self.blocks[s];
                    let l = Rotation2::new(-sb.yaw) * (b.pos - sb.pos);
                    l.x.abs() > sb.size / 2.0 || l.y.abs() > sb.size / 2.0
                }
                (None, Some(t)) if b.z0 > 0.0 => {
                    b.pos.x < t.min.x || b.pos.x > t.max.x || b.pos.y < t.min.y || b.pos.y > t.max.y
                }
                _ => false,
            };
            if off {
                let b = &mut self.blocks[i];
                b.fell = true;
                b.on = None;
                b.z0 = 0.0;
                b.vel = Vector3::zeros();
                for k in 0..self.blocks.len() {
                    if self.blocks[k].on == Some(i) {
                        self.blocks[k].on = None;
                        self.blocks[k].fell = true;
                        self.blocks[k].z0 = 0.0;
                    }
                }
            }
        }
    }

    /// Whether any box is still moving.
    pub fn moving(&self) -> bool {
        self.blocks.iter().any(|b| b.vel != Vector3::zeros())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_box(yaw: f64) -> World {
        World::new(
            vec![Block::new(0.2, 2.0, Vector2::new(0.9, 0.0), yaw, 0.3, None)],
            Some(Table {
                z: 0.3,
                min: Vector2::new(0.4, -0.4),
                max: Vector2::new(1.4, 0.4),
            }),
            0.4,
            0.5,
        )
    }

    /// Push along X from x0 to x1 at height z, `steps` steps, then stand still.
    fn push(w: &mut World, y: f64, x0: f64, x1: f64, steps: usize) {
        for k in 0..=steps {
            let x = x0 + (x1 - x0) * k as f64 / steps as f64;
            w.step(Vector3::new(x, y, 0.4), 1e-3);
        }
        for _ in 0..2000 {
            w.step(Vector3::new(x1, y, 0.4), 1e-3);
        }
    }

    #[test]
    fn when_pushed_square_on_expect_the_box_to_translate_with_the_plate() {
        let mut w = one_box(0.0);
        // plate front at x + 0.01; the back face is at 0.8
        push(&mut w, 0.0, 0.7, 1.2, 2000);
        let b = &w.blocks[0];
        let d = b.displacement();
        // the plate's front ends at 1.21, so the back face is there
        // ... and the box, let go at 0.25 m/s, slides on v^2 / (2 mu g)
        let slide = 0.25f64.powi(2) / (2.0 * 0.4 * GRAVITY);
        assert!((d.x - 0.41 - slide).abs() < 2e-3, "{d:?}");
        assert!(
            d.y.abs() < 1e-6 && b.turned().abs() < 1e-6,
            "{d:?} {}",
            b.turned()
        );
        assert!(!b.fell);
        // a pure translation takes mu m g
        assert!(
            (w.max_force - 0.4 * 2.0 * GRAVITY).abs() < 0.05,
            "{}",
            w.max_force
        );
    }

    #[test]
    fn when_pushed_off_centre_expect_the_box_to_turn() {
        let mut w = one_box(0.0);
        push(&mut w, 0.07, 0.7, 1.1, 2000);
        let b = &w.blocks[0];
        // pushed left of its centre, it turns clockwise
        assert!(b.turned() < -0.02, "turned {} rad", b.turned());
        assert!(b.moved() > 0.1);
    }

    #[test]
    fn when_the_box_starts_turned_expect_the_plate_to_square_it_up() {
        let mut w = one_box(3f64.to_radians());
        push(&mut w, 0.0, 0.7, 1.2, 2000);
        let b = &w.blocks[0];
        // it turned by its own start angle: its back face now lies flush with the plate
        assert!(
            b.yaw.abs() < 0.5f64.to_radians(),
            "yaw {} deg",
            b.yaw.to_degrees()
        );
        assert!((b.turned() + 3f64.to_radians()).abs() < 0.5f64.to_radians());
    }

    #[test]
    fn when_pushed_past_the_table_edge_expect_the_box_to_fall_off() {
        let mut w = one_box(0.0);
        push(&mut w, 0.0, 0.7, 1.45, 2000);
        assert!(w.blocks[0].fell);
    }

    #[test]
    fn when_let_go_fast_expect_the_box_to_slide_on_and_stop() {
        let mut w = one_box(0.0);
        // 1 m/s, then the tool jumps back out of the way
        for k in 0..200 {
            w.step(Vector3::new(0.79 + 0.001 * f64::from(k), 0.0, 0.4), 1e-3);
        }
        let at = w.blocks[0].pos.x;
        for _ in 0..1000 {
            w.step(Vector3::new(0.5, 0.0, 0.4), 1e-3);
        }
        let slid = w.blocks[0].pos.x - at;
        // v^2 / (2 mu g) = 1 / 7.85 = 12.7 cm
        assert!(
            (slid - 1.0 / (2.0 * 0.4 * GRAVITY)).abs() < 0.01,
            "slid {slid} m"
        );
        assert!(!w.moving());
    }

    #[test]
    fn when_the_tool_misses_the_box_expect_nothing_to_move() {
        let mut w = one_box(0.0);
        push(&mut w, 0.3, 0.7, 1.2, 1000);
        push(&mut w, 0.0, 0.5, 0.75, 1000);
        assert_eq!(w.blocks[0].moved(), 0.0);
        // above it
        for k in 0..1000 {
            w.step(Vector3::new(0.7 + 0.0005 * f64::from(k), 0.0, 0.6), 1e-3);
        }
        assert_eq!(w.blocks[0].moved(), 0.0);
        assert_eq!(w.contact_steps, 0);
    }

    #[test]
    fn when_the_middle_box_is_pushed_expect_the_top_to_ride_and_the_bottom_to_stay() {
        let s = 0.2;
        let blocks = vec![
            Block::new(s, 2.0, Vector2::new(1.0, 0.0), 0.0, 0.0, None),
            Block::new(s, 2.0, Vector2::new(1.0, 0.0), 0.0, s, Some(0)),
            Block::new(s, 2.0, Vector2::new(1.0, 0.0), 0.0, 2.0 * s, Some(1)),
        ];
        let mut w = World::new(blocks, None, 0.4, 0.5);
        for k in 0..=1000 {
            w.step(Vector3::new(0.85 + 0.00008 * f64::from(k), 0.0, 0.3), 1e-3);
        }
        let (b, m, t) = (&w.blocks[0], &w.blocks[1], &w.blocks[2]);
        assert_eq!(b.moved(), 0.0);
        assert!(
            (m.displacement().x - 0.04).abs() < 2e-3,
            "{:?}",
            m.displacement()
        );
        assert!((t.displacement() - m.displacement()).norm() < 1e-12);
        // two boxes' weight on the support
        assert!(
            (w.max_force - 0.4 * 4.0 * GRAVITY).abs() < 0.1,
            "{}",
            w.max_force
        );
        // pushed on until the middle box's centre leaves the bottom one: both upper boxes fall
        for k in 0..=2000 {
            w.step(Vector3::new(0.93 + 0.0001 * f64::from(k), 0.0, 0.3), 1e-3);
        }
        assert!(w.blocks[1].fell && w.blocks[2].fell);
    }
}
