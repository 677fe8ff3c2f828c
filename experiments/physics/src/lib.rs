//! The experiments' world in a rigid-body engine (rapier3d): the Smart5's links, read from the
//! project's URDF with their collision boxes, moved every control period to the drive's axis
//! positions (kinematic targets), a flat tool on the flange, and boxes that slide, turn, tip, fall
//! and push each other, on a table or the floor.
//!
//! Place in the data flow: after the drive, in `smart5_experiments`' runs: each period the
//! drive's axes pose the arm, the world steps, the forces the boxes put on the arm come back as the
//! drive's load torques ([`Scene::load_torques`]), and the judges read the boxes' poses.
//! `smart5_experiments` builds the tasks' scenes in it (docs/experiments.md, "The world in the
//! engine").
//!
//! # The model
//!
//! - The arm's links are *kinematic*: their poses are set from the drive's axes by the project's
//!   own forward kinematics ([`smart5_urdf::RobotModel`]), so the world never disagrees with the
//!   drive about where the arm is; the engine gives them the velocity of that motion, and a box
//!   they hit is pushed as by an arm of infinite mass (the real arm's 4,000 N m-class drives do not
//!   yield to a 1-2 kg box). Their collision shapes are the URDF's `<collision>` boxes, read by
//!   `rapier3d-urdf`.
//! - The boxes are dynamic cuboids with the mass the experiment gives them. Friction is set per
//!   pair of parts ([`Materials`]), not combined from the two colliders' values as the engine does
//!   by default: a contact hook gives a box on the table, the floor or another box
//!   `mu_support`, and a box against the tool or a link `mu_tool`.
//! - Units: metres, kilograms, seconds; Z up, as the URDF. The engine works in `f32`.
//! - Determinism: rapier's `enhanced-determinism` feature is on and the world is stepped on one
//!   thread, so one scene run twice on one machine gives the same poses bit for bit (tested).

use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::parry::bounding_volume::{Aabb, BoundingVolume};
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfRobot};
use smart5_urdf::{Frame, RobotModel};

/// Gravity, m/s^2.
pub const GRAVITY: f64 = 9.81;

/// The engine's solver settings that differ from rapier's defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solver {
    /// Substeps per step (rapier's `num_solver_iterations`).
    pub iterations: usize,
    /// How far apart two parts start to get predicted contacts, m (rapier's
    /// `normalized_prediction_distance`, the world being in metres).
    pub prediction: f64,
    /// Whether a step far from boxes that all sleep may leave the engine unstepped ([`Scene::step`]).
    pub idle_steps: bool,
}

impl Solver {
    /// rapier's own defaults (four substeps, 2 cm), set for a 1/60 s step, and the engine
    /// stepped every time.
    pub const RAPIER: Solver = Solver {
        iterations: 4,
        prediction: 0.02,
        idle_steps: false,
    };

    fn apply(&self, p: &mut IntegrationParameters) {
        p.num_solver_iterations = self.iterations.max(1);
        p.normalized_prediction_distance = self.prediction.max(0.0) as f32;
    }
}

impl Default for Solver {
    /// The experiments': two substeps of 0.5 ms at the 1 ms step, contacts predicted 5 mm ahead
    /// (the fastest part, a box falling from the top of a stack, moves 3.4 mm in a step), and idle
    /// steps. Over 20 reproductions of each task they give the same reaches and pushes correct as
    /// rapier's defaults and a push distance 0.043 cm longer, at 0.42-0.59 of the time
    /// (docs/experiments.md, `--example solver_check`).
    fn default() -> Self {
        Solver {
            iterations: 2,
            prediction: 0.005,
            idle_steps: true,
        }
    }
}

/// Friction and restitution of the world's contacts, per pair of parts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Materials {
    /// Coulomb friction between a box and what it stands on (the table, the floor, another box).
    pub mu_support: f64,
    /// Coulomb friction between the tool or an arm link and a box.
    pub mu_tool: f64,
    /// Restitution of every contact (boxes of cardboard and wood barely bounce).
    pub restitution: f64,
}

impl Default for Materials {
    fn default() -> Self {
        Self {
            mu_support: 0.4,
            mu_tool: 0.5,
            restitution: 0.0,
        }
    }
}

/// The tool on the flange, an L-shaped pusher: a square bar from the flange face down its axis
/// (the flange frame's Z) to the depth of `point`, a bar from there along the frame's X to
/// `point`, and a paddle centred on `point`, facing the frame's -X turned by `tilt` about its Y
/// toward the flange (its face normal (-cos tilt, 0, -sin tilt)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tool {
    /// The paddle's centre in the flange's frame, m (Y is 0: the tool is in the frame's XZ plane).
    pub point: [f64; 3],
    /// The paddle's turn about the flange's Y, rad.
    pub tilt: f64,
    /// Paddle width, along the flange frame's Y, m.
    pub width: f64,
    /// Paddle height, in its plane across the width, m.
    pub height: f64,
    /// Paddle thickness, m.
    pub thickness: f64,
    /// The bars' square section, m.
    pub bar: f64,
}

impl Default for Tool {
    /// A paddle 10 cm wide, 6 cm tall, 2 cm thick on the flange's axis 12 cm below its face (no
    /// forward bar), facing the frame's -X.
    fn default() -> Self {
        Self {
            point: [0.0, 0.0, 0.12],
            tilt: 0.0,
            width: 0.10,
            height: 0.06,
            thickness: 0.02,
            bar: 0.03,
        }
    }
}

/// What a box is: its edge, mass and start pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxSpec {
    /// Edge of the cube, m.
    pub size: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Centre at the start, m.
    pub centre: [f64; 3],
    /// Yaw at the start, rad.
    pub yaw: f64,
}

/// A table: a slab whose top is at `z`, over the rectangle `min`..`max` (top-down), on legs the
/// boxes never meet (the slab reaches down to the floor).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TableSpec {
    /// Top, m.
    pub z: f64,
    /// Corner of least X and Y, m.
    pub min: [f64; 2],
    /// Corner of largest X and Y, m.
    pub max: [f64; 2],
}

/// A box's pose, read from the engine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxPose {
    /// Centre, m.
    pub centre: [f64; 3],
    /// Orientation as a unit quaternion (x, y, z, w).
    pub rotation: [f64; 4],
}

impl BoxPose {
    /// The angle between the box's up axis and the world's, rad: 0 standing, about pi/2 on its side.
    pub fn tilt(&self) -> f64 {
        let [x, y, _, _] = self.rotation;
        // z component of the rotated unit Z: 1 - 2 (x^2 + y^2)
        (1.0 - 2.0 * (x * x + y * y)).clamp(-1.0, 1.0).acos()
    }
    /// The turn about the world's Z of the box's X axis, rad (+-pi): its yaw, for a box standing.
    pub fn yaw(&self) -> f64 {
        let [x, y, z, w] = self.rotation;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }
}

/// Which body of the scene a contact is with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Part {
    /// An arm link, by its index in [`Scene::link_names`].
    Link(usize),
    /// The tool.
    Tool,
    /// A box, by its index.
    Box(usize),
    /// The table or the floor.
    Support,
}

/// The world: the arm, the tool, boxes, a table and the floor.
pub struct Scene {
    world: PhysicsWorld,
    robot: RobotModel,
    /// The arm's links: URDF name, the number of joints from the root to it along the flange's
    /// chain (every link is on that chain: a serial arm), its body.
    links: Vec<(String, usize, RigidBodyHandle)>,
    flange: smart5_urdf::Chain,
    /// The flange chain's frames at the last posed axes (scratch, kept to not allocate per step).
    frames: Vec<Frame>,
    /// The axes `frames` were computed at.
    posed: Option<[f64; 6]>,
    /// Each arm body's (the links', the tool's) pose at the last posed axes (scratch).
    targets: Vec<(RigidBodyHandle, Pose)>,
    /// The boxes' bounding boxes, as the last idle test found them (scratch).
    box_aabbs: Vec<Aabb>,
    /// Whether the last step was idle ([`Scene::step`]): the engine was not stepped.
    idle: bool,
    /// Whether a step may be idle ([`Solver::idle_steps`]).
    allow_idle: bool,
    tool: RigidBodyHandle,
    tool_spec: Tool,
    materials: Materials,
    boxes: Vec<RigidBodyHandle>,
    parts: std::collections::HashMap<ColliderHandle, Part>,
    /// Every pair of parts that has touched, in the order first seen.
    touched: Vec<(Part, Part)>,
    /// Steps taken.
    pub steps: u64,
    /// Of those, the idle ones: the arm only moved, far from boxes that all slept ([`Scene::step`]).
    pub idle_steps: u64,
}

/// Why a scene cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The URDF did not load.
    #[error("the robot model: {0}")]
    Urdf(String),
    /// A box or table that cannot exist.
    #[error("{0}")]
    Spec(String),
}

/// What a collider is, in its `user_data`: the friction hook reads it.
const SUPPORT: u128 = 0;
const BOX: u128 = 1;
const ARM: u128 = 2;

/// The contact hook that gives each pair of parts its friction ([`Materials`]).
struct Friction {
    support: f32,
    tool: f32,
}

impl PhysicsHooks for Friction {
    fn modify_solver_contacts(&self, c: &mut ContactModificationContext<'_>) {
        let class = |h: ColliderHandle| c.colliders.get(h).map_or(SUPPORT, |c| c.user_data);
        let (a, b) = (class(c.collider1), class(c.collider2));
        let mu = if a == ARM || b == ARM {
            self.tool
        } else {
            self.support
        };
        if let Some(m) = c.rigid_mut() {
            *m.friction = mu;
        }
    }
}

/// Two parts closer than this touch, m. The engine also keeps contacts it predicts up to its
/// prediction distance ahead ([`Solver::prediction`]; 2 cm by rapier's default, which the reach
/// stacks' 2 cm gaps lie within); those push nothing until the parts meet, and are not counted as
/// touching.
pub const TOUCH: f64 = 5e-4;

/// How near the arm may come to a box, beyond the contact prediction distance
/// ([`Solver::prediction`]), before a step is no longer idle ([`Scene::step`]), m: well over the
/// farthest an arm part moves in a step (Table I's speeds move the flange at most about 4 mm in
/// 1 ms), so that the engine sees every approach before the parts meet.
pub const IDLE_MARGIN: f64 = 0.015;

/// Whether a contact pair has a point where its parts touch ([`TOUCH`]).
fn in_touch(pair: &ContactPair) -> bool {
    pair.manifolds().iter().any(|m| {
        m.data
            .solver_contacts
            .iter()
            .any(|c| f64::from(c.dist) <= TOUCH)
    })
}

/// The committed Smart5 URDF's links as rapier3d-urdf builds them (kinematic bodies, colliders
/// from the `<collision>` shapes, friction and restitution still to set), with the URDF's link
/// names: read once in a process (a reach's world is built some 18,000 times in an experiment).
fn arm_links() -> Result<&'static (UrdfRobot, Vec<String>), SceneError> {
    static ARM_LINKS: std::sync::OnceLock<Result<(UrdfRobot, Vec<String>), String>> =
        std::sync::OnceLock::new();
    ARM_LINKS
        .get_or_init(|| {
            let options = UrdfLoaderOptions {
                create_colliders_from_collision_shapes: true,
                create_colliders_from_visual_shapes: false,
                apply_imported_mass_props: true,
                make_roots_fixed: true,
                collider_blueprint: ColliderBuilder::default(),
                ..UrdfLoaderOptions::default()
            };
            let (urdf, desc) =
                UrdfRobot::from_str(smart5_urdf::SMART5_URDF, options, std::path::Path::new("."))
                    .map_err(|e| e.to_string())?;
            let names = desc.links.iter().map(|l| l.name.clone()).collect();
            Ok((urdf, names))
        })
        .as_ref()
        .map_err(|e| SceneError::Urdf(e.clone()))
}

/// The pose of the link `n` joints down a chain posed as `frames` (the root for 0).
fn link_pose(frames: &[Frame], n: usize) -> ::nalgebra::Isometry3<f64> {
    n.checked_sub(1)
        .and_then(|i| frames.get(i))
        .map_or_else(::nalgebra::Isometry3::identity, |f| f.link)
}

fn pose(iso: &::nalgebra::Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.into_inner();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

impl Scene {
    /// The arm (the committed Smart5 URDF) at the axes `q`, the tool, no boxes, the floor at Z = 0,
    /// stepped every `dt` seconds.
    pub fn new(q: [f64; 6], dt: f64, tool: Tool, m: Materials) -> Result<Self, SceneError> {
        let robot = RobotModel::smart5();
        let (urdf, names) = arm_links()?;
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -GRAVITY as f32);
        world.integration_parameters.dt = dt as f32;
        Solver::default().apply(&mut world.integration_parameters);
        let flange = robot
            .flange_chain()
            .map_err(|e| SceneError::Urdf(e.to_string()))?
            .clone();
        let mut frames = Vec::new();
        flange
            .frames(&q, &mut frames)
            .map_err(|e| SceneError::Urdf(e.to_string()))?;
        let mut parts = std::collections::HashMap::new();
        let mut links = Vec::new();
        // each arm body's pose at `q`, as a step leaves them
        let mut targets = Vec::new();
        for link in urdf.links.iter().cloned() {
            let name = names.get(link.urdf_link_index).cloned().unwrap_or_default();
            let Ok(chain) = robot.chain(&name) else {
                continue;
            };
            if !chain.is_prefix_of(&flange) {
                return Err(SceneError::Urdf(format!(
                    "link {name} is not on the chain to the flange: the scene poses a serial arm"
                )));
            }
            let mut body = link.body;
            body.set_body_type(RigidBodyType::KinematicPositionBased, true);
            let at = pose(&link_pose(&frames, chain.len()));
            body.set_position(at, true);
            let handle = world.insert_body(body);
            targets.push((handle, at));
            for c in link.colliders {
                // what the loader's blueprint would have given them, read once for every scene
                let mut c = c.collider;
                c.set_friction(m.mu_tool as f32);
                c.set_restitution(m.restitution as f32);
                c.user_data = ARM;
                let ch = world.insert_collider(c, Some(handle));
                parts.insert(ch, Part::Link(links.len()));
            }
            links.push((name, chain.len(), handle));
        }
        let at = link_pose(&frames, flange.len());
        let tool_body = world.insert_body(
            RigidBodyBuilder::kinematic_position_based()
                .pose(pose(&at))
                .build(),
        );
        targets.push((tool_body, pose(&at)));
        // the bar down the flange's axis, the bar forward, the paddle
        let [px, _, pz] = tool.point.map(|v| v as f32);
        let b = (tool.bar / 2.0) as f32;
        let pieces = [
            ColliderBuilder::cuboid(b, b, pz.abs() / 2.0).translation(Vector::new(
                0.0,
                0.0,
                pz / 2.0,
            )),
            ColliderBuilder::cuboid(px.abs() / 2.0, b, b).translation(Vector::new(
                px / 2.0,
                0.0,
                pz,
            )),
            ColliderBuilder::cuboid(
                (tool.thickness / 2.0) as f32,
                (tool.width / 2.0) as f32,
                (tool.height / 2.0) as f32,
            )
            .position(Pose::from_parts(
                Vector::new(px, 0.0, pz),
                Rotation::from_rotation_y(-tool.tilt as f32),
            )),
        ];
        for piece in pieces {
            let c = piece
                .friction(m.mu_tool as f32)
                .restitution(m.restitution as f32)
                .user_data(ARM);
            let tc = world.insert_collider(c, Some(tool_body));
            parts.insert(tc, Part::Tool);
        }
        let floor = ColliderBuilder::cuboid(10.0, 10.0, 0.5)
            .translation(Vector::new(0.0, 0.0, -0.5))
            .friction(m.mu_support as f32)
            .restitution(m.restitution as f32)
            .user_data(SUPPORT);
        let fc = world.insert_collider(floor, None);
        parts.insert(fc, Part::Support);
        Ok(Self {
            world,
            robot,
            links,
            flange,
            frames,
            posed: Some(q),
            targets,
            box_aabbs: Vec::new(),
            idle: false,
            allow_idle: true,
            tool: tool_body,
            tool_spec: tool,
            materials: m,
            boxes: Vec::new(),
            parts,
            touched: Vec::new(),
            steps: 0,
            idle_steps: 0,
        })
    }

    /// Add a table.
    pub fn add_table(&mut self, t: TableSpec) -> Result<(), SceneError> {
        if !(t.z > 0.0 && t.max[0] > t.min[0] && t.max[1] > t.min[1]) {
            return Err(SceneError::Spec(format!(
                "a table needs a top above the floor and a positive area: {t:?}"
            )));
        }
        let half = [
            (t.max[0] - t.min[0]) / 2.0,
            (t.max[1] - t.min[1]) / 2.0,
            t.z / 2.0,
        ];
        let c = ColliderBuilder::cuboid(half[0] as f32, half[1] as f32, half[2] as f32)
            .translation(Vector::new(
                ((t.min[0] + t.max[0]) / 2.0) as f32,
                ((t.min[1] + t.max[1]) / 2.0) as f32,
                half[2] as f32,
            ))
            .friction(self.materials.mu_support as f32)
            .restitution(self.materials.restitution as f32)
            .user_data(SUPPORT);
        let h = self.world.insert_collider(c, None);
        self.parts.insert(h, Part::Support);
        Ok(())
    }

    /// Add a box; returns its index.
    pub fn add_box(&mut self, b: BoxSpec) -> Result<usize, SceneError> {
        if !(b.size > 0.0 && b.mass > 0.0) {
            return Err(SceneError::Spec(format!(
                "a box needs a positive size and mass: {b:?}"
            )));
        }
        let h = b.size / 2.0;
        let body = RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(
                Vector::new(b.centre[0] as f32, b.centre[1] as f32, b.centre[2] as f32),
                Rotation::from_rotation_z(b.yaw as f32),
            ))
            .build();
        let handle = self.world.insert_body(body);
        let c = ColliderBuilder::cuboid(h as f32, h as f32, h as f32)
            .mass(b.mass as f32)
            .friction(self.materials.mu_support as f32)
            .restitution(self.materials.restitution as f32)
            .user_data(BOX)
            .active_hooks(ActiveHooks::MODIFY_SOLVER_CONTACTS);
        let ch = self.world.insert_collider(c, Some(handle));
        let i = self.boxes.len();
        self.parts.insert(ch, Part::Box(i));
        self.boxes.push(handle);
        Ok(i)
    }

    /// One step with the arm at axes `q` at its end.
    ///
    /// An *idle* step ([`Solver::idle_steps`], on in the experiments), when every box sleeps (the
    /// engine put it to sleep at rest, or [`Scene::sleep_boxes`]) and no part of the arm at `q`
    /// comes within [`IDLE_MARGIN`] of a box beyond the contact prediction distance, moves the
    /// arm's bodies to `q` without stepping the engine: a sleeping body is not simulated and only
    /// a contact wakes it, so the step could change nothing else. The next step that is not idle
    /// moves the arm from there, with that motion's velocity.
    pub fn step(&mut self, q: [f64; 6]) {
        self.posed = None;
        self.targets.clear();
        if self.flange.frames(&q, &mut self.frames).is_ok() {
            self.posed = Some(q);
            for (_, n, h) in &self.links {
                self.targets.push((*h, pose(&link_pose(&self.frames, *n))));
            }
            self.targets
                .push((self.tool, pose(&link_pose(&self.frames, self.flange.len()))));
        }
        self.steps += 1;
        self.idle = self.allow_idle && self.boxes_awake() == 0 && !self.arm_near_boxes();
        if self.idle {
            self.idle_steps += 1;
            for (h, p) in &self.targets {
                if let Some(b) = self.world.bodies.get_mut(*h) {
                    b.set_position(*p, false);
                }
            }
            return;
        }
        for (h, p) in &self.targets {
            if let Some(b) = self.world.bodies.get_mut(*h) {
                b.set_next_kinematic_position(*p);
            }
        }
        let hooks = Friction {
            support: self.materials.mu_support as f32,
            tool: self.materials.mu_tool as f32,
        };
        self.world.step_with_events(&hooks, &());
        for pair in self.world.narrow_phase.contact_pairs() {
            if !in_touch(pair) {
                continue;
            }
            let (Some(&a), Some(&b)) = (
                self.parts.get(&pair.collider1),
                self.parts.get(&pair.collider2),
            ) else {
                continue;
            };
            if !self
                .touched
                .iter()
                .any(|&(x, y)| (x, y) == (a, b) || (x, y) == (b, a))
            {
                self.touched.push((a, b));
            }
        }
    }

    /// Whether a part of the arm posed at [`Scene::step`]'s targets comes within [`IDLE_MARGIN`]
    /// and the prediction distance of a box (their bounding boxes, one loosened by both, overlap).
    fn arm_near_boxes(&mut self) -> bool {
        let margin = IDLE_MARGIN as f32
            + self
                .world
                .integration_parameters
                .normalized_prediction_distance;
        let (bodies, colliders) = (&self.world.bodies, &self.world.colliders);
        let aabbs = |h: RigidBodyHandle, at: Pose| {
            bodies.get(h).into_iter().flat_map(move |b| {
                b.colliders().iter().filter_map(move |&c| {
                    let c = colliders.get(c)?;
                    let local = c.position_wrt_parent().copied().unwrap_or(Pose::IDENTITY);
                    Some(c.shape().compute_aabb(&(at * local)))
                })
            })
        };
        self.box_aabbs.clear();
        for &h in &self.boxes {
            if let Some(at) = bodies.get(h).map(|b| *b.position()) {
                self.box_aabbs.extend(aabbs(h, at));
            }
        }
        let boxes = &self.box_aabbs;
        self.targets.iter().any(|&(h, at)| {
            aabbs(h, at).any(|a| {
                let a = a.loosened(margin);
                boxes.iter().any(|b| a.intersects(b))
            })
        })
    }

    /// Put every box to sleep (they must be at rest: [`Scene::boxes_at_rest`]), as the engine
    /// would once they had rested for its sleep time; a contact wakes them. Not while a part of
    /// the arm is near a box (within [`IDLE_MARGIN`] and the prediction distance, as posed by the
    /// last step): returns whether they were put to sleep. rapier 0.36 flags a body asleep
    /// without taking it out of its island, and where the arm keeps that island awake the
    /// engine then moves the box under gravity without its contacts: a stack settled beside the
    /// tool and put to sleep fell through the floor (a test). The engine puts such boxes to sleep
    /// itself once they rest.
    pub fn sleep_boxes(&mut self) -> bool {
        if self.arm_near_boxes() {
            return false;
        }
        for &h in &self.boxes {
            if let Some(b) = self.world.bodies.get_mut(h) {
                b.sleep();
            }
        }
        true
    }

    /// The forces the boxes put on the arm (every link and the tool) in the last step, each with
    /// the part it acts on and its point (world, N and m): the contact impulses the engine solved,
    /// normal and friction, over the step's length.
    pub fn arm_contacts(&self) -> Vec<(Part, [f64; 3], [f64; 3])> {
        let mut out = Vec::new();
        self.each_arm_contact(|part, force, point| out.push((part, force, point)));
        out
    }

    /// [`Scene::arm_contacts`], one at a time (the load reads them every step: no list).
    fn each_arm_contact(&self, mut f: impl FnMut(Part, [f64; 3], [f64; 3])) {
        let dt = f64::from(self.world.integration_parameters.dt);
        if self.idle {
            return;
        }
        for pair in self.world.narrow_phase.contact_pairs() {
            let (Some(&a), Some(&b)) = (
                self.parts.get(&pair.collider1),
                self.parts.get(&pair.collider2),
            ) else {
                continue;
            };
            // the arm's side and whether it is the pair's first collider
            let (part, first) = match (a, b) {
                (Part::Link(_) | Part::Tool, Part::Box(_)) => (a, true),
                (Part::Box(_), Part::Link(_) | Part::Tool) => (b, false),
                _ => continue,
            };
            let Some(c1) = self.world.colliders.get(pair.collider1) else {
                continue;
            };
            for m in pair.manifolds() {
                for pt in &m.points {
                    // the impulses the contact applied to the first collider's body: along the
                    // normal (which points from the first to the second, so the push is against
                    // it) and the friction, solved in world space
                    let on_first =
                        -m.data.normal * pt.data.impulse + pt.data.warmstart_tangent_world;
                    let force = if first { on_first } else { -on_first };
                    let p = c1.position() * pt.local_p1;
                    f(
                        part,
                        [force.x, force.y, force.z].map(|v| f64::from(v) / dt),
                        [p.x, p.y, p.z].map(f64::from),
                    );
                }
            }
        }
    }

    /// The torques on axes 1-3 that the boxes' forces on the arm ([`Scene::arm_contacts`]) put on
    /// the drive at axes `q`: for each force, the transpose of its point's position Jacobian in
    /// the axes before its link (each column the joint's axis crossed with its arm to the point,
    /// from one forward-kinematics pass) times the force. The drive's load torque, as `J^T f` for
    /// the tool force is in the quasi-static world.
    pub fn load_torques(&self, q: [f64; 6]) -> [f64; 3] {
        let mut tau = [0.0; 3];
        // the frames the step posed, if it posed these axes (else posed here, if anything touches)
        let mut own = Vec::new();
        let frames: &[Frame] = if self.posed == Some(q) {
            &self.frames
        } else {
            let mut any = false;
            self.each_arm_contact(|_, _, _| any = true);
            if !any || self.flange.frames(&q, &mut own).is_err() {
                return tau;
            }
            &own
        };
        self.each_arm_contact(|part, f, p| {
            let joints = match part {
                Part::Link(i) => self.links.get(i).map_or(0, |l| l.1),
                Part::Tool => self.flange.len(),
                _ => 0,
            };
            let p = ::nalgebra::Vector3::from(p);
            let f = ::nalgebra::Vector3::from(f);
            let actuated = frames[..joints.min(frames.len())]
                .iter()
                .filter(|j| j.kind != smart5_urdf::JointKind::Fixed);
            for (t, j) in tau.iter_mut().zip(actuated) {
                *t += j.point_velocity(&p).dot(&f);
            }
        });
        tau
    }

    /// Box `i`'s pose.
    pub fn box_pose(&self, i: usize) -> Option<BoxPose> {
        let b = self.world.bodies.get(*self.boxes.get(i)?)?;
        let p = b.position();
        let (t, r) = (p.translation, p.rotation);
        Some(BoxPose {
            centre: [f64::from(t.x), f64::from(t.y), f64::from(t.z)],
            rotation: [
                f64::from(r.x),
                f64::from(r.y),
                f64::from(r.z),
                f64::from(r.w),
            ],
        })
    }

    /// Whether every box is at rest: asleep, or slower than 1 mm/s and 0.01 rad/s.
    pub fn boxes_at_rest(&self) -> bool {
        self.boxes.iter().all(|&h| {
            self.world.bodies.get(h).is_none_or(|b| {
                b.is_sleeping() || (b.linvel().length() < 1e-3 && b.angvel().length() < 1e-2)
            })
        })
    }

    /// Whether the tool or a link touched a box in the last step (a contact point at most
    /// [`TOUCH`] apart).
    pub fn arm_touching(&self) -> bool {
        !self.idle
            && self.world.narrow_phase.contact_pairs().any(|pair| {
                in_touch(pair)
                    && matches!(
                        (
                            self.parts.get(&pair.collider1),
                            self.parts.get(&pair.collider2)
                        ),
                        (Some(Part::Link(_) | Part::Tool), Some(Part::Box(_)))
                            | (Some(Part::Box(_)), Some(Part::Link(_) | Part::Tool))
                    )
            })
    }

    /// The step's length, s.
    pub fn dt(&self) -> f64 {
        f64::from(self.world.integration_parameters.dt)
    }

    /// How many boxes are awake (not asleep in the engine: moving, or touched in the last half
    /// second).
    pub fn boxes_awake(&self) -> usize {
        self.boxes
            .iter()
            .filter(|&&h| self.world.bodies.get(h).is_some_and(|b| !b.is_sleeping()))
            .count()
    }

    /// Set the solver's settings ([`Solver::default`] when the scene is made).
    pub fn set_solver(&mut self, solver: Solver) {
        solver.apply(&mut self.world.integration_parameters);
        self.allow_idle = solver.idle_steps;
    }

    /// The number of boxes.
    pub fn box_count(&self) -> usize {
        self.boxes.len()
    }

    /// Every pair of parts that has touched so far ([`TOUCH`]), in the order first seen.
    pub fn touched(&self) -> &[(Part, Part)] {
        &self.touched
    }

    /// Whether `a` and `b` have touched.
    pub fn have_touched(&self, a: Part, b: Part) -> bool {
        self.touched
            .iter()
            .any(|&(x, y)| (x, y) == (a, b) || (x, y) == (b, a))
    }

    /// The arm's link names, in [`Part::Link`] order.
    pub fn link_names(&self) -> Vec<&str> {
        self.links.iter().map(|(n, _, _)| n.as_str()).collect()
    }

    /// The robot model the arm is posed by.
    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    /// The tool.
    pub fn tool(&self) -> Tool {
        self.tool_spec
    }
}
