//! Distances between a capsule's axis segment and obstacle shapes.
//!
//! Every function returns the distance from the segment to the shape's surface
//! (negative when the segment enters the shape), the closest point on the segment, and
//! the unit normal pointing from the shape towards that point. The gradient of the
//! distance with respect to a motion of the segment point is the normal (the envelope
//! theorem: moving along the segment does not change the distance to first order).

use nalgebra::{Point3, UnitQuaternion, Vector3};

/// An obstacle shape in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A sphere.
    Sphere {
        /// Centre, m.
        center: Point3<f64>,
        /// Radius, m.
        radius_m: f64,
    },
    /// An oriented box.
    Box {
        /// Centre, m.
        center: Point3<f64>,
        /// Orientation (box frame to world).
        rotation: UnitQuaternion<f64>,
        /// Half extents along the box axes, m.
        half_extents_m: Vector3<f64>,
    },
    /// A cylinder around its local z axis.
    Cylinder {
        /// Centre, m.
        center: Point3<f64>,
        /// Orientation (cylinder frame to world).
        rotation: UnitQuaternion<f64>,
        /// Radius, m.
        radius_m: f64,
        /// Half of its height, m.
        half_height_m: f64,
    },
}

/// The result of a segment–shape distance query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proximity {
    /// Distance from the segment to the shape's surface, m (negative inside).
    pub distance_m: f64,
    /// Closest point on the segment, world frame.
    pub point: Point3<f64>,
    /// Unit vector from the shape towards `point` (the distance gradient).
    pub normal: Vector3<f64>,
}

impl Shape {
    /// The shape's centre.
    pub fn center(&self) -> Point3<f64> {
        match self {
            Shape::Sphere { center, .. } | Shape::Box { center, .. } | Shape::Cylinder { center, .. } => *center,
        }
    }

    /// The same shape moved by `offset`.
    pub fn translated(&self, offset: &Vector3<f64>) -> Shape {
        let mut s = *self;
        match &mut s {
            Shape::Sphere { center, .. } | Shape::Box { center, .. } | Shape::Cylinder { center, .. } => {
                *center += offset;
            }
        }
        s
    }

    /// Whether every dimension is finite and positive.
    pub fn is_valid(&self) -> bool {
        let c = self.center();
        let finite = c.coords.iter().all(|v| v.is_finite());
        finite
            && match self {
                Shape::Sphere { radius_m, .. } => radius_m.is_finite() && *radius_m > 0.0,
                Shape::Box { half_extents_m, rotation, .. } => {
                    half_extents_m.iter().all(|v| v.is_finite() && *v > 0.0)
                        && rotation.coords.iter().all(|v| v.is_finite())
                }
                Shape::Cylinder { radius_m, half_height_m, rotation, .. } => {
                    radius_m.is_finite()
                        && *radius_m > 0.0
                        && half_height_m.is_finite()
                        && *half_height_m > 0.0
                        && rotation.coords.iter().all(|v| v.is_finite())
                }
            }
    }

    /// Signed distance from a point to the surface and the outward unit normal.
    pub fn point_distance(&self, p: &Point3<f64>) -> (f64, Vector3<f64>) {
        match self {
            Shape::Sphere { center, radius_m } => {
                let d = p - center;
                let n = d.norm();
                let normal = if n > 1e-12 { d / n } else { Vector3::z() };
                (n - radius_m, normal)
            }
            Shape::Box { center, rotation, .. } | Shape::Cylinder { center, rotation, .. } => {
                let (d, n) = self.local_distance(&rotation.inverse_transform_vector(&(p - center)));
                (d, rotation.transform_vector(&n))
            }
        }
    }

    /// Signed distance and normal of a point given in the shape's own frame (box and
    /// cylinder; a sphere's frame is its centre, unrotated).
    fn local_distance(&self, local: &Vector3<f64>) -> (f64, Vector3<f64>) {
        match self {
            Shape::Sphere { radius_m, .. } => {
                let n = local.norm();
                (n - radius_m, if n > 1e-12 { local / n } else { Vector3::z() })
            }
            Shape::Box { half_extents_m, .. } => {
                let q = local.abs() - half_extents_m;
                let outside = q.map(|v| v.max(0.0));
                let out_n = outside.norm();
                if out_n > 0.0 {
                    let dir = Vector3::from_fn(|i, _| outside[i] * local[i].signum());
                    (out_n, dir / out_n)
                } else {
                    // Inside: distance to the nearest face.
                    let (i, _) = q.argmax();
                    let mut dir = Vector3::zeros();
                    dir[i] = if local[i] >= 0.0 { 1.0 } else { -1.0 };
                    (q[i], dir)
                }
            }
            Shape::Cylinder { radius_m, half_height_m, .. } => {
                let r = (local.x * local.x + local.y * local.y).sqrt();
                let radial_dir = if r > 1e-12 { Vector3::new(local.x / r, local.y / r, 0.0) } else { Vector3::x() };
                let dr = r - radius_m;
                let dz = local.z.abs() - half_height_m;
                let zdir = Vector3::new(0.0, 0.0, local.z.signum());
                if dr > 0.0 && dz > 0.0 {
                    let v = radial_dir * dr + zdir * dz;
                    let n = v.norm();
                    (n, v / n)
                } else if dr > dz {
                    (dr, radial_dir)
                } else {
                    (dz, zdir)
                }
            }
        }
    }
}

/// How far above the band's level an end of a flat stretch may lie, m.
const EDGE_TOLERANCE_M: f64 = 1e-6;

/// Bracket width at which the searches along a segment stop, m: far below anything the
/// barrier rows can resolve (the golden-section search this replaces stopped at 1e-5
/// of the segment's length, 6 µm on the upper arm).
const SEARCH_TOLERANCE_M: f64 = 1e-7;

/// A root of `g`, which is non-decreasing on `[lo, hi]` with `g(lo) < 0 < g(hi)`.
///
/// Regula falsi with the Illinois modification, and a bisection every third step, so that
/// a jump of `g` (a subgradient inside a box) cannot stall it: a smooth `g` converges
/// superlinearly (4–8 evaluations here), anything monotone at least linearly. Stops when
/// the bracket is narrower than `tol` (in units of the parameter) and returns its
/// endpoint with the smaller `|g|`.
fn bracketed_root(
    mut g: impl FnMut(f64) -> f64,
    (mut lo, mut g_lo): (f64, f64),
    (mut hi, mut g_hi): (f64, f64),
    tol: f64,
) -> f64 {
    // Which end was kept last time: the Illinois step halves the value of an end kept twice.
    let mut kept = 0i8;
    for i in 0..64 {
        if hi - lo <= tol {
            break;
        }
        let secant = lo - g_lo * (hi - lo) / (g_hi - g_lo);
        let t = if i % 3 == 2 || !(secant > lo && secant < hi) { 0.5 * (lo + hi) } else { secant };
        let g_t = g(t);
        if g_t == 0.0 {
            return t;
        }
        if g_t < 0.0 {
            (lo, g_lo) = (t, g_t);
            if kept == 1 {
                g_hi *= 0.5;
            }
            kept = 1;
        } else {
            (hi, g_hi) = (t, g_t);
            if kept == -1 {
                g_lo *= 0.5;
            }
            kept = -1;
        }
    }
    if -g_lo <= g_hi { lo } else { hi }
}

/// Closest approach between the segment `a`–`b` and `shape`.
///
/// Spheres have a closed form. For boxes and cylinders the distance is convex along the
/// segment, and its derivative along it is the surface normal dotted with the segment's
/// direction (the normal is the distance's gradient; inside the shape a subgradient), a
/// non-decreasing function: the closest point is an end of the segment or the root of
/// that derivative, found by [`bracketed_root`].
pub fn segment_proximity(a: &Point3<f64>, b: &Point3<f64>, shape: &Shape) -> Proximity {
    let (center, rotation) = match shape {
        Shape::Sphere { center, .. } => {
            // Closed form: the closest point of the segment to the centre.
            let ab = b - a;
            let len2 = ab.norm_squared();
            let t = if len2 > 0.0 { ((center - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let p = a + ab * t;
            let (d, n) = shape.point_distance(&p);
            return Proximity { distance_m: d, point: p, normal: n };
        }
        Shape::Box { center, rotation, .. } | Shape::Cylinder { center, rotation, .. } => (center, rotation),
    };
    // Search in the shape's frame: the segment is transformed once.
    let la = rotation.inverse_transform_vector(&(a - center));
    let lb = rotation.inverse_transform_vector(&(b - center));
    let lab = lb - la;
    let len = lab.norm();
    let slope = |t: f64| shape.local_distance(&(la + lab * t)).1.dot(&lab);
    let g0 = slope(0.0);
    let t = if len <= SEARCH_TOLERANCE_M || g0 >= 0.0 {
        0.0
    } else {
        let g1 = slope(1.0);
        if g1 <= 0.0 { 1.0 } else { bracketed_root(slope, (0.0, g0), (1.0, g1), SEARCH_TOLERANCE_M / len) }
    };
    let (d, n_local) = shape.local_distance(&(la + lab * t));
    Proximity { distance_m: d, point: a + (b - a) * t, normal: rotation.transform_vector(&n_local) }
}

/// The ends of the stretch of the segment that is within `band_m` of its closest
/// approach (the distance is convex along the segment, so that stretch is an interval).
/// Returns `None` when the stretch is shorter than `min_len_m`: a unique closest point.
///
/// When the segment runs parallel to a face (or along a cylinder's side) the closest point
/// is not unique, and tilting the segment brings one end of that stretch closer while the
/// chosen point stays put; constraining both ends covers it.
pub fn flat_stretch(
    a: &Point3<f64>,
    b: &Point3<f64>,
    shape: &Shape,
    closest: &Proximity,
    band_m: f64,
    min_len_m: f64,
) -> Option<(Point3<f64>, Point3<f64>)> {
    let (center, rotation) = match shape {
        // The distance to a sphere's centre is strictly convex along a line: a unique
        // closest point.
        Shape::Sphere { .. } => return None,
        Shape::Box { center, rotation, .. } | Shape::Cylinder { center, rotation, .. } => (center, rotation),
    };
    let len = (b - a).norm();
    if len <= min_len_m {
        return None;
    }
    let ab = b - a;
    let t0 = ((closest.point - a).dot(&ab) / (len * len)).clamp(0.0, 1.0);
    let level = closest.distance_m + band_m;
    // Evaluate in the shape's frame: the segment is transformed once.
    let la = rotation.inverse_transform_vector(&(a - center));
    let lab = rotation.inverse_transform_vector(&ab);
    let f = |t: f64| shape.local_distance(&(la + lab * t)).0;
    // Quick test: is the distance still within the band a little way either side?
    let probe = (0.5 * min_len_m / len).min(1.0);
    let (lo_in, hi_in) = (f((t0 - probe).max(0.0)) <= level, f((t0 + probe).min(1.0)) <= level);
    if !lo_in && !hi_in {
        return None;
    }
    // The edge of the band on each side of t0: where f reaches `level`, within 1 µm
    // above it. The signed distance of a convex shape is convex along a line, so Newton's
    // method from the outside end (the derivative is the normal dotted with the segment)
    // approaches the edge from outside without ever passing it, quadratically near it:
    // 2–4 evaluations. A step that stalls or leaves the interval falls back on
    // `bracketed_root`.
    let with_slope = |t: f64| {
        let (d, n) = shape.local_distance(&(la + lab * t));
        (d - level, n.dot(&lab))
    };
    let edge = |inside: f64, outside: f64| {
        let (mut t, (mut h, mut g)) = (outside, with_slope(outside));
        for _ in 0..8 {
            if h <= EDGE_TOLERANCE_M {
                return t;
            }
            let next = t - h / g;
            // Strictly between `inside` and `t`.
            if !((next - inside) * (t - inside) > 0.0 && (t - next) * (t - inside) > 0.0) {
                break;
            }
            t = next;
            (h, g) = with_slope(t);
        }
        if h <= EDGE_TOLERANCE_M {
            return t;
        }
        let h_in = (f(inside) - level).min(-f64::MIN_POSITIVE);
        let tol = EDGE_TOLERANCE_M / len;
        let h_of = |t: f64| f(t) - level;
        let root = if inside < t {
            bracketed_root(h_of, (inside, h_in), (t, h), tol)
        } else {
            -bracketed_root(|s| h_of(-s), (-inside, h_in), (-t, h), tol)
        };
        if f(root) <= level + EDGE_TOLERANCE_M { root } else { inside }
    };
    let t_lo = if lo_in { edge(t0, 0.0) } else { t0 };
    let t_hi = if hi_in { edge(t0, 1.0) } else { t0 };
    ((t_hi - t_lo) * len >= min_len_m).then(|| (a + ab * t_lo, a + ab * t_hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(a: &Point3<f64>, b: &Point3<f64>, s: &Shape) -> f64 {
        (0..=20_000).map(|i| s.point_distance(&(a + (b - a) * (i as f64 / 20_000.0))).0).fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn a_segment_along_a_face_has_a_flat_stretch() {
        let b = Shape::Box {
            center: Point3::origin(),
            rotation: UnitQuaternion::identity(),
            half_extents_m: Vector3::new(0.1, 0.1, 0.2),
        };
        // Vertical segment 0.3 m from the +x face, longer than the face.
        let (a, e) = (Point3::new(0.4, 0.0, -1.0), Point3::new(0.4, 0.0, 1.0));
        let p = segment_proximity(&a, &e, &b);
        assert!((p.distance_m - 0.3).abs() < 1e-9);
        let (lo, hi) = flat_stretch(&a, &e, &b, &p, 0.003, 0.01).expect("flat along the face");
        assert!(lo.z < -0.19 && hi.z > 0.19 && lo.z > -0.3 && hi.z < 0.3, "{lo:?} {hi:?}");
        // A segment pointing at the box has a unique closest point.
        let (a, e) = (Point3::new(0.4, 0.0, 0.0), Point3::new(1.4, 0.0, 0.0));
        let p = segment_proximity(&a, &e, &b);
        assert!(flat_stretch(&a, &e, &b, &p, 0.003, 0.01).is_none());
    }

    #[test]
    fn point_distances_of_each_shape() {
        let s = Shape::Sphere { center: Point3::new(1.0, 0.0, 0.0), radius_m: 0.5 };
        assert!((s.point_distance(&Point3::new(3.0, 0.0, 0.0)).0 - 1.5).abs() < 1e-15);
        let b = Shape::Box {
            center: Point3::origin(),
            rotation: UnitQuaternion::identity(),
            half_extents_m: Vector3::new(1.0, 2.0, 3.0),
        };
        let (d, n) = b.point_distance(&Point3::new(2.0, 3.0, 0.0));
        assert!((d - 2f64.sqrt()).abs() < 1e-12);
        assert!((n - Vector3::new(1.0, 1.0, 0.0).normalize()).norm() < 1e-12);
        assert!((b.point_distance(&Point3::new(0.5, 0.0, 0.0)).0 + 0.5).abs() < 1e-12, "inside: negative");
        let c = Shape::Cylinder {
            center: Point3::origin(),
            rotation: UnitQuaternion::identity(),
            radius_m: 1.0,
            half_height_m: 1.0,
        };
        assert!((c.point_distance(&Point3::new(3.0, 0.0, 0.0)).0 - 2.0).abs() < 1e-12);
        assert!((c.point_distance(&Point3::new(0.0, 0.0, 4.0)).0 - 3.0).abs() < 1e-12);
        assert!((c.point_distance(&Point3::new(4.0, 0.0, 5.0)).0 - 5.0).abs() < 1e-12);
    }

    proptest::proptest! {
        #[test]
        fn segment_search_finds_the_minimum(
            a in proptest::array::uniform3(-2.0f64..2.0), b in proptest::array::uniform3(-2.0f64..2.0),
            rot in proptest::array::uniform3(-3.0f64..3.0), kind in 0usize..3,
        ) {
            let (a, b) = (Point3::from(a), Point3::from(b));
            let rotation = UnitQuaternion::from_scaled_axis(Vector3::from(rot));
            let shape = match kind {
                0 => Shape::Sphere { center: Point3::new(0.1, 0.2, 0.3), radius_m: 0.4 },
                1 => Shape::Box { center: Point3::new(0.1, 0.2, 0.3), rotation, half_extents_m: Vector3::new(0.3, 0.2, 0.5) },
                _ => Shape::Cylinder { center: Point3::new(0.1, 0.2, 0.3), rotation, radius_m: 0.3, half_height_m: 0.4 },
            };
            let p = segment_proximity(&a, &b, &shape);
            let reference = brute(&a, &b, &shape);
            // The search narrows the parameter to 1e-5 of the length; at a box edge the
            // distance grows linearly from the minimum, so allow 2e-5 of the length.
            let len = (b - a).norm();
            proptest::prop_assert!(p.distance_m <= reference + 1e-9 + 2e-5 * len, "{} vs {}", p.distance_m, reference);
            // The sampled reference is an upper bound of the true minimum (5e-4 m sampling).
            proptest::prop_assert!(p.distance_m >= reference - 5e-4, "{} vs {}", p.distance_m, reference);
            proptest::prop_assert!((p.normal.norm() - 1.0).abs() < 1e-9);
        }

        #[test]
        fn segment_search_matches_a_fine_golden_section(
            a in proptest::array::uniform3(-2.0f64..2.0), b in proptest::array::uniform3(-2.0f64..2.0),
            rot in proptest::array::uniform3(-3.0f64..3.0), box_shape in proptest::bool::ANY,
        ) {
            let (a, b) = (Point3::from(a), Point3::from(b));
            let rotation = UnitQuaternion::from_scaled_axis(Vector3::from(rot));
            let shape = if box_shape {
                Shape::Box { center: Point3::new(0.1, 0.2, 0.3), rotation, half_extents_m: Vector3::new(0.3, 0.2, 0.5) }
            } else {
                Shape::Cylinder { center: Point3::new(0.1, 0.2, 0.3), rotation, radius_m: 0.3, half_height_m: 0.4 }
            };
            // Golden section to machine precision, and both ends.
            let f = |t: f64| shape.point_distance(&(a + (b - a) * t)).0;
            let (mut lo, mut hi) = (0.0f64, 1.0f64);
            for _ in 0..80 {
                let (x1, x2) = (hi - 0.618_033_988_749_895 * (hi - lo), lo + 0.618_033_988_749_895 * (hi - lo));
                if f(x1) <= f(x2) { hi = x2 } else { lo = x1 }
            }
            let reference = f(0.5 * (lo + hi)).min(f(0.0)).min(f(1.0));
            let p = segment_proximity(&a, &b, &shape);
            // Outside the distance is smooth and the search superlinear; inside it is a
            // maximum of faces, with a kink at the minimum that the bracket pins to 1e-7 m.
            let tol = if reference > 0.0 { 1e-9 } else { 2e-7 };
            proptest::prop_assert!((p.distance_m - reference).abs() < tol, "{} vs {}", p.distance_m, reference);
            proptest::prop_assert!((shape.point_distance(&p.point).0 - p.distance_m).abs() < 1e-12);
            if let Some((lo, hi)) = flat_stretch(&a, &b, &shape, &p, 0.003, 0.01) {
                // Both ends lie within the band (to its edge's tolerance), at least the
                // minimum length apart.
                for end in [lo, hi] {
                    proptest::prop_assert!(shape.point_distance(&end).0 <= p.distance_m + 0.003 + EDGE_TOLERANCE_M + 1e-12);
                }
                proptest::prop_assert!((hi - lo).norm() >= 0.01 - 1e-12);
            }
        }
    }
}
