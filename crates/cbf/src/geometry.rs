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

/// Iterations of the golden-section search along the segment (the distance to a convex
/// shape is convex along a line, so the search converges to the closest point); 24
/// iterations narrow it to 1e-5 of the segment's length (6 µm on the upper arm).
const SEARCH_ITERATIONS: usize = 24;

/// Closest approach between the segment `a`–`b` and `shape`.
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
    let f = |t: f64| shape.local_distance(&(la + lab * t)).0;
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    const INV_PHI: f64 = 0.618_033_988_749_894_9;
    let mut x1 = hi - INV_PHI * (hi - lo);
    let mut x2 = lo + INV_PHI * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..SEARCH_ITERATIONS {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - INV_PHI * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + INV_PHI * (hi - lo);
            f2 = f(x2);
        }
    }
    let mut best = 0.5 * (lo + hi);
    let mut best_d = f(best);
    for t in [0.0, 1.0] {
        let d = f(t);
        if d < best_d {
            best = t;
            best_d = d;
        }
    }
    let (d, n_local) = shape.local_distance(&(la + lab * best));
    Proximity { distance_m: d, point: a + (b - a) * best, normal: rotation.transform_vector(&n_local) }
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
    // Bisect for the last t on each side that is still within the band.
    let edge = |inside: f64, outside: f64| {
        let (mut i, mut o) = (inside, outside);
        if f(o) <= level {
            return o;
        }
        for _ in 0..12 {
            let m = 0.5 * (i + o);
            if f(m) <= level { i = m } else { o = m }
        }
        i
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
    }
}
