//! Pictures of the cell: MuJoCo's own renderer (mujoco-rs's `renderer`), headless
//! through EGL, so that a prediction can be looked at and not only read.
//!
//! A [`CellRenderer`] owns its compiled scene, its data and the OpenGL context, and draws
//! the cell at a joint state with the bodies where a snapshot has them, plus an
//! [`Overlay`]: tool paths as chains of thin capsules, marked points as small spheres,
//! and clearance zones as translucent shells (each object's shape grown by the clearance
//! in force). The pictures come from a camera of the scene (`overview` in the shipped
//! one) at [`WIDTH`] × [`HEIGHT`], the scene's offscreen buffer size.
//!
//! What is pictured:
//! - [`prediction_views`]: a prediction's start, its nominal rollout's end, each verified
//!   alternative and an overview with a legend (`hrc predict --render`);
//! - [`animation`]: the rollout the robot proposes, frame by frame;
//! - [`comparison`]: a predicted against a recorded tool path (`hrc validate --render`);
//! - [`live`]: the synced cell with the zones and a proposal's path, for the operator
//!   panel (a smaller renderer, [`CellRenderer::with_size`]).
//!
//! Every path is a traced rollout ([`Predictor::trace`]) or a recorded one, never
//! redrawn from anything else, so a picture shows what was predicted or what happened.
//!
//! **No display needed.** mujoco-rs opens the first EGL device that gives a context;
//! without a GPU that is Mesa's software device (`libegl-mesa0`). When there is none,
//! [`CellRenderer::new`] fails with [`RenderError::NoContext`], which says what to
//! install; nothing else of the twin needs OpenGL.
//!
//! The context belongs to the thread that made it current: a renderer is used from the
//! thread that built it (it is not `Send`).

use mujoco_rs::prelude::*;
use mujoco_rs::renderer::{MjRenderer, RendererError};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use hrc_config::{CellConfig, fill_obstacles};

use crate::plant::CellIndex;
use crate::predictor::{BodyState, PredictError, Prediction, PredictionSpec, Predictor, Snapshot, TracePoint};
use crate::{Scene, TwinError};

/// Picture width, px (the shipped scene's `offwidth`).
pub const WIDTH: usize = 1280;
/// Picture height, px (the shipped scene's `offheight`).
pub const HEIGHT: usize = 720;
/// The camera a picture is taken from unless another is named.
pub const DEFAULT_CAMERA: &str = "overview";

/// The geom group of the arm's capsules (ur10e.xml's default class).
const ARM_GEOM_GROUP: usize = 3;
/// Most overlay geoms in one picture (what does not fit is left out).
const MAX_USER_GEOMS: usize = 1000;
/// A drawn path has a segment per this much travel of the tool, m.
const PATH_STEP_M: f64 = 0.015;
/// Radius of a drawn tool path, m.
const PATH_RADIUS_M: f64 = 0.006;
/// Radius of a marked point, m.
const MARKER_RADIUS_M: f64 = 0.025;

/// Why a picture could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// No OpenGL context could be opened headless.
    #[error(
        "no OpenGL context for headless rendering ({0}); on Debian install Mesa's EGL (libegl1 libegl-mesa0 \
         libgl1-mesa-dri) — the prediction itself needs none"
    )]
    NoContext(String),
    /// The scene has no camera of that name.
    #[error("the scene has no camera named {name:?} (it has: {known})")]
    Camera {
        /// The name asked for.
        name: String,
        /// The scene's cameras.
        known: String,
    },
    /// The scene's offscreen buffer is smaller than a picture (or a picture is empty).
    #[error(
        "the scene's offscreen buffer is {width}×{height}; pictures need {need_width}×{need_height} (<visual><global offwidth offheight>)"
    )]
    Buffer {
        /// Its width, px.
        width: i32,
        /// Its height, px.
        height: i32,
        /// The picture's width, px.
        need_width: usize,
        /// The picture's height, px.
        need_height: usize,
    },
    /// The scene could not be loaded.
    #[error(transparent)]
    Twin(#[from] TwinError),
    /// A rollout to picture could not be run.
    #[error("cannot trace the rollout to draw: {0}")]
    Predict(#[from] PredictError),
    /// MuJoCo's renderer failed while drawing.
    #[error("rendering failed: {0}")]
    Render(#[source] RendererError),
}

/// A clearance zone: a shape grown by the clearance in force, drawn translucent.
#[derive(Debug, Clone, PartialEq)]
pub struct Shell {
    /// The object's shape where it stands.
    pub shape: hrc_cbf::geometry::Shape,
    /// The clearance, m.
    pub clearance_m: f64,
    /// Colour, RGBA in [0, 1].
    pub rgba: [f32; 4],
}

/// What a picture shows besides the cell.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overlay {
    /// Tool paths, world frame, m, each with its colour (RGBA in [0, 1]).
    pub paths: Vec<(Vec<[f64; 3]>, [f32; 4])>,
    /// Marked points (a contact, where the arm stops), world frame, m, with colour.
    pub markers: Vec<([f64; 3], [f32; 4])>,
    /// Clearance zones.
    pub shells: Vec<Shell>,
}

/// An RGB picture, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct Picture {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// `width × height × 3` bytes.
    pub rgb: Vec<u8>,
}

/// How a renderer lights the cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Finish {
    /// As the scene says: its lights cast shadows.
    Full,
    /// No shadows: MuJoCo's shadow pass renders the scene once more per light, which
    /// on a software rasteriser is most of a frame's cost (the live view's choice).
    Draft,
}

/// The cell, drawn headless.
pub struct CellRenderer {
    data: MjData<Box<MjModel>>,
    index: CellIndex,
    renderer: MjRenderer,
    width: usize,
    height: usize,
}

impl std::fmt::Debug for CellRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CellRenderer").finish_non_exhaustive()
    }
}

impl CellRenderer {
    /// A renderer of `scene` from its camera `camera` (default [`DEFAULT_CAMERA`]), of
    /// [`WIDTH`] × [`HEIGHT`] pictures.
    pub fn new(scene: &Scene, camera: Option<&str>) -> Result<Self, RenderError> {
        Self::with_size(scene, camera, WIDTH, HEIGHT, Finish::Full)
    }

    /// A renderer of `width` × `height` pictures (at most the scene's offscreen buffer)
    /// lit as `finish` says: the operator panel's live view is smaller and without
    /// shadows.
    pub fn with_size(
        scene: &Scene,
        camera: Option<&str>,
        width: usize,
        height: usize,
        finish: Finish,
    ) -> Result<Self, RenderError> {
        let mut model = scene.compile()?;
        if finish == Finish::Draft {
            model.light_castshadow_mut().fill(false);
        }
        let index = CellIndex::resolve(&mut model)?;
        let global = &model.ffi().vis.global;
        if (global.offwidth as usize) < width || (global.offheight as usize) < height || width == 0 || height == 0 {
            return Err(RenderError::Buffer {
                width: global.offwidth,
                height: global.offheight,
                need_width: width,
                need_height: height,
            });
        }
        let name = camera.unwrap_or(DEFAULT_CAMERA);
        let Some(cam) = model.name_to_id(MjtObjBase::mjOBJ_CAMERA, name) else {
            let known: Vec<String> = (0..model.ffi().ncam as usize)
                .filter_map(|c| model.id_to_name(MjtObjBase::mjOBJ_CAMERA, c).map(str::to_owned))
                .collect();
            let known = if known.is_empty() { "none".to_owned() } else { known.join(", ") };
            return Err(RenderError::Camera { name: name.to_owned(), known });
        };
        // The arm's capsules are in geom group 3, which MuJoCo hides by default.
        let mut opts = MjvOption::default();
        opts.geomgroup[ARM_GEOM_GROUP] = 1;
        let renderer = MjRenderer::builder()
            .opts(opts)
            .width(width as u32)
            .height(height as u32)
            .num_visual_user_geom(MAX_USER_GEOMS as u32)
            .camera(MjvCamera::new_fixed(cam))
            .build(&model)
            .map_err(|e| match e {
                RendererError::GlutinError(g) => RenderError::NoContext(g.to_string()),
                other => RenderError::Render(other),
            })?;
        let mut data = MjData::new(Box::new(model));
        if data.model().ffi().nkey > 0 {
            let _ = data.reset_keyframe(0);
        }
        Ok(CellRenderer { data, index, renderer, width, height })
    }

    /// The cell with the arm at `q_rad`, the bodies where `bodies` has them (the others
    /// where the scene puts them) and `overlay` drawn over it.
    pub fn render(
        &mut self,
        q_rad: &[f64; 6],
        bodies: &[BodyState],
        overlay: &Overlay,
    ) -> Result<Picture, RenderError> {
        for (i, q) in q_rad.iter().enumerate() {
            self.data.qpos_mut()[self.index.qpos_adr[i]] = *q;
        }
        for b in bodies {
            if let Some(m) = self.index.mocap_id(&b.name) {
                self.data.mocap_pos_mut()[m] = b.position_m;
                self.data.mocap_quat_mut()[m] = b.quaternion_wxyz;
            }
        }
        self.data.forward();
        self.renderer.sync_data(&mut self.data).map_err(RenderError::Render)?;
        let scene = self.renderer.user_scene_mut();
        scene.clear_geom();
        draw(scene, overlay);
        self.renderer.render().map_err(RenderError::Render)?;
        let rgb = self.renderer.rgb_flat().map(<[u8]>::to_vec).unwrap_or_default();
        Ok(Picture { width: self.width, height: self.height, rgb })
    }
}

/// Adds the overlay's geoms to `scene`: shells, markers, then paths thinned to a point every
/// [`PATH_STEP_M`] of travel (a software rasteriser pays for every capsule: 2000
/// capsules took 1.7 s a picture, a hundred take a tenth of that), then markers.
fn draw(scene: &mut MjvScene, overlay: &Overlay) {
    const EYE: [f64; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    for shell in &overlay.shells {
        use hrc_cbf::geometry::Shape;
        let c = shell.clearance_m;
        match &shell.shape {
            Shape::Sphere { center, radius_m } => {
                add(scene, MjtGeom::mjGEOM_SPHERE, [radius_m + c, 0.0, 0.0], (*center).into(), EYE, shell.rgba);
            }
            Shape::Box { center, rotation, half_extents_m } => {
                let h = half_extents_m.add_scalar(c);
                add(scene, MjtGeom::mjGEOM_BOX, h.into(), (*center).into(), mat(rotation), shell.rgba);
            }
            Shape::Cylinder { center, rotation, radius_m, half_height_m } => {
                let size = [radius_m + c, half_height_m + c, 0.0];
                add(scene, MjtGeom::mjGEOM_CYLINDER, size, (*center).into(), mat(rotation), shell.rgba);
            }
            #[allow(unreachable_patterns)]
            _ => {}
        }
    }
    for (p, rgba) in &overlay.markers {
        add(scene, MjtGeom::mjGEOM_SPHERE, [MARKER_RADIUS_M, 0.0, 0.0], *p, EYE, *rgba);
    }
    for (path, rgba) in &overlay.paths {
        let mut from = match path.first() {
            Some(p) => *p,
            None => continue,
        };
        for (k, p) in path.iter().enumerate().skip(1) {
            let gap = (Vector3::from(*p) - Vector3::from(from)).norm();
            if gap < PATH_STEP_M && k + 1 < path.len() || gap < 1e-6 {
                continue;
            }
            match add(scene, MjtGeom::mjGEOM_CAPSULE, [PATH_RADIUS_M, 0.0, 0.0], from, EYE, *rgba) {
                Some(g) => g.connect(PATH_RADIUS_M, from, *p),
                None => return,
            }
            from = *p;
        }
    }
}

/// One decoration geom, if the scene has room for it.
fn add(
    scene: &mut MjvScene,
    kind: MjtGeom,
    size: [f64; 3],
    pos: [f64; 3],
    mat: [f64; 9],
    rgba: [f32; 4],
) -> Option<&mut MjvGeom> {
    // SAFETY: a sphere, box, cylinder or capsule whose `matid` and `texid` stay -1 (no
    // material, no texture, set by mjv_initGeom) and which is neither a flex nor a skin:
    // the renderer indexes nothing with them.
    unsafe { scene.try_create_geom(kind, Some(size), Some(pos), Some(mat), Some(rgba)) }.ok()
}

/// A rotation as MuJoCo's row-major 3 × 3 matrix.
fn mat(q: &UnitQuaternion<f64>) -> [f64; 9] {
    let m: Matrix3<f64> = q.to_rotation_matrix().into_inner();
    [m[(0, 0)], m[(0, 1)], m[(0, 2)], m[(1, 0)], m[(1, 1)], m[(1, 2)], m[(2, 0)], m[(2, 1)], m[(2, 2)]]
}

/// A picture of a prediction and the file stem it is written under.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// `start`, `nominal`, `alternative-1`, …, `overview`.
    pub name: String,
    /// What it shows.
    pub picture: Picture,
}

/// The path of the task as asked.
const NOMINAL_RGBA: [f32; 4] = [0.9, 0.1, 0.05, 1.0];
/// The alternatives' paths, in order.
const ALTERNATIVE_RGBA: [[f32; 4]; 4] =
    [[0.05, 0.35, 0.95, 1.0], [0.0, 0.65, 0.2, 1.0], [0.7, 0.1, 0.8, 1.0], [0.95, 0.6, 0.0, 1.0]];
/// The goal.
const GOAL_RGBA: [f32; 4] = [1.0, 0.85, 0.0, 1.0];
/// Where a rollout ends: reached, stopped short, in contact.
const END_RGBA: [[f32; 4]; 3] = [[0.1, 0.8, 0.1, 1.0], [0.95, 0.95, 0.95, 1.0], [1.0, 0.0, 1.0, 1.0]];
/// Clearance zones of objects; the operator's.
const SHELL_RGBA: [[f32; 4]; 2] = [[0.2, 0.5, 1.0, 0.22], [1.0, 0.3, 0.2, 0.22]];

/// One rollout as pictured: its path and how it ended.
struct Pictured {
    points: Vec<TracePoint>,
    clearance_m: Vec<f64>,
    rgba: [f32; 4],
    label: String,
    end: [f32; 4],
}

/// The pictures of prediction `p` of `spec` from `snap` (`hrc predict --render`):
/// - `start`: the cell at the snapshot, the goal and every clearance zone in force;
/// - `nominal`: the task as asked, at its rollout's end, its tool path drawn and its end
///   marked (green reached, white stopped short, magenta in contact);
/// - `alternative-N`: each verified alternative the same way, in its own colour, with
///   its relaxed zones;
/// - `overview`: every path side by side over the start, with a legend naming each
///   alternative's relaxation and time.
///
/// Each path is the traced rollout of its limits ([`Predictor::trace`]): the one the
/// prediction verified.
pub fn prediction_views(
    r: &mut CellRenderer,
    predictor: &Predictor,
    snap: &Snapshot,
    spec: &PredictionSpec,
    p: &Prediction,
) -> Result<Vec<View>, RenderError> {
    let end_of = |reached: bool, contact: bool| END_RGBA[if contact { 2 } else { usize::from(!reached) }];
    let nominal = predictor.trace(snap, spec)?;
    let mut runs = vec![Pictured {
        end: end_of(nominal.rollout.reached, !nominal.rollout.contacts.is_empty()),
        points: nominal.points,
        clearance_m: spec.clearance_m.clone(),
        rgba: NOMINAL_RGBA,
        label: format!("as asked: {}", outcome(&nominal.rollout)),
    }];
    // Alternatives are verified ones only; numbered as `hrc predict` prints them.
    for (k, a) in p.alternatives.iter().enumerate() {
        let t = predictor.trace(snap, &a.spec(spec))?;
        runs.push(Pictured {
            end: end_of(t.rollout.reached, !t.rollout.contacts.is_empty()),
            points: t.points,
            clearance_m: a.clearance_m.clone(),
            rgba: ALTERNATIVE_RGBA[k % ALTERNATIVE_RGBA.len()],
            label: format!("option {}: {}, {}", k + 1, relaxation(predictor.config(), spec, a), outcome(&t.rollout)),
        });
    }
    let cfg = predictor.config();
    let goal = (spec.goal_m, GOAL_RGBA);
    let mut views = Vec::with_capacity(runs.len() + 2);
    let start = Overlay { paths: Vec::new(), markers: vec![goal], shells: shells(cfg, snap, &spec.clearance_m, 0.0) };
    views.push(View { name: "start".into(), picture: r.render(&snap.q_rad, &snap.bodies, &start)? });
    for (k, run) in runs.iter().enumerate() {
        let Some(last) = run.points.last() else { continue };
        let overlay = Overlay {
            paths: vec![(run.points.iter().map(|t| t.tcp_m).collect(), run.rgba)],
            markers: vec![goal, (last.tcp_m, run.end)],
            shells: shells(cfg, snap, &run.clearance_m, last.t_s),
        };
        let bodies = bodies_at(snap, last.t_s);
        let name = if k == 0 { "nominal".to_owned() } else { format!("alternative-{k}") };
        views.push(View { name, picture: r.render(&last.q_rad, &bodies, &overlay)? });
    }
    let overview = Overlay {
        paths: runs.iter().map(|run| (run.points.iter().map(|t| t.tcp_m).collect(), run.rgba)).collect(),
        markers: std::iter::once(goal)
            .chain(runs.iter().filter_map(|run| run.points.last().map(|l| (l.tcp_m, run.end))))
            .collect(),
        shells: shells(cfg, snap, &spec.clearance_m, 0.0),
    };
    let mut picture = r.render(&snap.q_rad, &snap.bodies, &overview)?;
    let legend: Vec<(String, [f32; 4])> = runs.iter().map(|run| (run.label.clone(), run.rgba)).collect();
    picture = legend_over(picture, &legend);
    views.push(View { name: "overview".into(), picture });
    Ok(views)
}

/// How a rollout ended, in a few words.
fn outcome(r: &crate::predictor::Rollout) -> String {
    match (r.time_to_goal_s, r.contacts.first()) {
        (Some(t), _) => format!("reaches the goal in {t:.1} s"),
        (None, Some((_, other, t))) => format!("touches {} after {t:.1} s", other.replace('_', " ")),
        (None, None) => format!("stops {:.0} cm short", r.final_error_m * 100.0),
    }
}

/// What an alternative gives up, in a few words.
fn relaxation(cfg: &CellConfig, spec: &PredictionSpec, a: &crate::predictor::Alternative) -> String {
    let mut parts: Vec<String> = cfg
        .obstacles
        .iter()
        .zip(a.clearance_m.iter().zip(&spec.clearance_m))
        .filter(|(_, (got, asked))| (*got - *asked).abs() > 1e-9)
        .map(|(o, (got, _))| format!("{:.0} cm from {}", got * 100.0, o.body.replace('_', " ")))
        .collect();
    if (a.speed_scale - spec.speed_scale).abs() > 1e-9 {
        parts.push(format!("{:.0} % speed", a.speed_scale * 100.0));
    }
    if parts.is_empty() { "no relaxation".to_owned() } else { parts.join(", ") }
}

/// The snapshot's bodies where a rollout has them `t_s` after it.
fn bodies_at(snap: &Snapshot, t_s: f64) -> Vec<BodyState> {
    snap.bodies.iter().map(|b| BodyState { position_m: b.pose_at(t_s).position.into(), ..b.clone() }).collect()
}

/// The clearance zones in force `t_s` after the snapshot: the operator's separation and
/// each object's clearance (configuration order), around the shapes the barriers use.
fn shells(cfg: &CellConfig, snap: &Snapshot, clearance_m: &[f64], t_s: f64) -> Vec<Shell> {
    // A prediction needs every body; a snapshot without one has no zones to draw.
    let found: Option<Vec<&BodyState>> =
        cfg.tracked_bodies().map(|n| snap.bodies.iter().find(|b| b.name == n)).collect();
    let Some(bodies) = found else { return Vec::new() };
    let mut obstacles = Vec::with_capacity(bodies.len());
    fill_obstacles(cfg, clearance_m, |k| bodies[k].pose_at(t_s), &mut obstacles);
    obstacles
        .into_iter()
        .map(|o| Shell {
            rgba: SHELL_RGBA[usize::from(matches!(o.kind, hrc_cbf::controller::ObstacleKind::Operator))],
            shape: o.shape,
            clearance_m: o.clearance_m,
        })
        .collect()
}

/// The legend (a colour swatch and a line per path) drawn over the bottom-left corner
/// of a picture.
fn legend_over(picture: Picture, lines: &[(String, [f32; 4])]) -> Picture {
    let byte = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    let Picture { width, height: h, rgb } = picture;
    let mut f = hrc_plot::Figure::new(width as u32, h as u32);
    let longest = lines.iter().map(|(t, _)| t.chars().count()).max().unwrap_or(0) as f64;
    let height = 16.0 + 26.0 * lines.len() as f64;
    let top = h as f64 - 16.0 - height;
    f.rect(16.0, top, 56.0 + 12.0 * longest, height, [255, 255, 255]);
    for (k, (text, rgba)) in lines.iter().enumerate() {
        let y = top + 8.0 + 26.0 * k as f64;
        f.rect(26.0, y + 2.0, 22.0, 10.0, [byte(rgba[0]), byte(rgba[1]), byte(rgba[2])]);
        f.text(58.0, y, text.clone(), [20, 20, 20]);
    }
    Picture { width, height: h, rgb: f.raster_over(rgb) }
}

/// What the operator panel's live view draws over the synced cell.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LiveOverlay {
    /// The goal of the task under way or proposed, world frame, m.
    pub goal_m: Option<[f64; 3]>,
    /// The clearances in force or proposed, per configured object (configuration order),
    /// m; empty: no zones drawn.
    pub clearance_m: Vec<f64>,
    /// The proposed (or accepted) rollout's tool path, world frame, m, traced by
    /// [`Predictor::trace`].
    pub path: Vec<[f64; 3]>,
}

/// The cell as the twin has it synced (`snap`), for the operator panel: the arm, the
/// bodies, every clearance zone of `shown`, its goal and its path in the colour of the
/// first alternative (the one a proposal offers).
pub fn live(
    r: &mut CellRenderer,
    cfg: &CellConfig,
    snap: &Snapshot,
    shown: &LiveOverlay,
) -> Result<Picture, RenderError> {
    let overlay = Overlay {
        paths: if shown.path.is_empty() { Vec::new() } else { vec![(shown.path.clone(), ALTERNATIVE_RGBA[0])] },
        markers: shown.goal_m.map(|g| (g, GOAL_RGBA)).into_iter().collect(),
        shells: if shown.clearance_m.is_empty() { Vec::new() } else { shells(cfg, snap, &shown.clearance_m, 0.0) },
    };
    r.render(&snap.q_rad, &snap.bodies, &overlay)
}

/// Time between the frames of an animation, s.
pub const FRAME_S: f64 = 0.2;

/// The rollout the robot proposes, frame by frame every [`FRAME_S`] to its end and one
/// more at the end: the first verified alternative, or the task as asked when it works
/// or nothing verified. Each frame has the arm and the bodies where the rollout has
/// them, the path so far, the goal and the zones in force; the second value names it.
pub fn animation(
    r: &mut CellRenderer,
    predictor: &Predictor,
    snap: &Snapshot,
    spec: &PredictionSpec,
    p: &Prediction,
) -> Result<(Vec<Picture>, String), RenderError> {
    let (limits, rgba, name) = match p.alternatives.first() {
        Some(a) if !p.feasible => (a.spec(spec), ALTERNATIVE_RGBA[0], "option 1".to_owned()),
        _ => (spec.clone(), NOMINAL_RGBA, "the task as asked".to_owned()),
    };
    let traced = predictor.trace(snap, &limits)?;
    let cfg = predictor.config();
    let dt = cfg.cbf.dt_s;
    let every = ((FRAME_S / dt).round() as usize).max(1);
    let n = traced.points.len();
    let mut frames = Vec::with_capacity(n / every + 2);
    for k in (0..n).step_by(every).chain((n > 0 && (n - 1) % every != 0).then_some(n - 1)) {
        let at = &traced.points[k];
        let overlay = Overlay {
            paths: vec![(traced.points[..=k].iter().map(|t| t.tcp_m).collect(), rgba)],
            markers: vec![(spec.goal_m, GOAL_RGBA)],
            shells: shells(cfg, snap, &limits.clearance_m, at.t_s),
        };
        frames.push(r.render(&at.q_rad, &bodies_at(snap, at.t_s), &overlay)?);
    }
    Ok((frames, name))
}

/// A predicted path against a recorded one (`hrc validate --render`): the cell at the
/// snapshot the prediction started from, the predicted tool path in red, the recorded one
/// in blue, the goal and the zones in force, with a legend.
pub fn comparison(
    r: &mut CellRenderer,
    cfg: &CellConfig,
    snap: &Snapshot,
    goal_m: [f64; 3],
    clearance_m: &[f64],
    predicted: &[TracePoint],
    recorded: &[TracePoint],
) -> Result<Picture, RenderError> {
    let recorded_rgba = ALTERNATIVE_RGBA[0];
    let overlay = Overlay {
        paths: vec![
            (predicted.iter().map(|t| t.tcp_m).collect(), NOMINAL_RGBA),
            (recorded.iter().map(|t| t.tcp_m).collect(), recorded_rgba),
        ],
        markers: vec![(goal_m, GOAL_RGBA)],
        shells: shells(cfg, snap, clearance_m, 0.0),
    };
    let mut picture = r.render(&snap.q_rad, &snap.bodies, &overlay)?;
    let legend =
        [("predicted by the twin".to_owned(), NOMINAL_RGBA), ("recorded in the log".to_owned(), recorded_rgba)];
    picture = legend_over(picture, &legend);
    Ok(picture)
}
