//! The robot, the requirements and pose boxes, as plain arrays (validated in Python already).

/// Largest pose dimension (spatial robots).
pub const MAXN: usize = 6;
/// Largest number of cables the fixed-size hot paths support.
pub const MAXM: usize = 16;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Point2,
    Point3,
    Planar,
    Spatial,
}

impl Kind {
    pub fn parse(s: &str) -> Option<Kind> {
        match s {
            "point2" => Some(Kind::Point2),
            "point3" => Some(Kind::Point3),
            "planar" => Some(Kind::Planar),
            "spatial" => Some(Kind::Spatial),
            _ => None,
        }
    }
    /// Pose dimension n = number of wrench components.
    pub fn n(self) -> usize {
        match self {
            Kind::Point2 => 2,
            Kind::Point3 | Kind::Planar => 3,
            Kind::Spatial => 6,
        }
    }
    /// Number of position coordinates.
    pub fn npos(self) -> usize {
        match self {
            Kind::Point2 | Kind::Planar => 2,
            Kind::Point3 | Kind::Spatial => 3,
        }
    }
    /// True for pose coordinates that are angles (their resolution is eps_orientation).
    pub fn is_angle(self, k: usize) -> bool {
        k >= self.npos() && k < self.n()
    }
}

/// A robot: anchors a_i (base frame) and attachments b_i (platform frame), each padded to 3
/// coordinates, with half-width tolerances on every coordinate. Problems have one tolerance for
/// all anchor coordinates and one for all attachment coordinates; a sub-box of that tolerance box
/// (`geosplit`) is a robot whose nominal geometry is the sub-box's centre, with its own
/// half-width per coordinate.
#[derive(Clone, Debug)]
pub struct Robot {
    pub kind: Kind,
    pub anchors: Vec<[f64; 3]>,
    pub attachments: Vec<[f64; 3]>,
    pub tol_anchors: Vec<[f64; 3]>,
    pub tol_attachments: Vec<[f64; 3]>,
}

impl Robot {
    /// A robot with tolerance `ta` on every anchor coordinate and `tb` on every attachment one.
    pub fn new(kind: Kind, anchors: Vec<[f64; 3]>, attachments: Vec<[f64; 3]>, ta: f64, tb: f64) -> Robot {
        let m = anchors.len();
        Robot { kind, anchors, attachments, tol_anchors: vec![[ta; 3]; m], tol_attachments: vec![[tb; 3]; m] }
    }
    /// The same geometry without tolerances.
    pub fn exact(&self) -> Robot {
        let m = self.m();
        Robot { tol_anchors: vec![[0.0; 3]; m], tol_attachments: vec![[0.0; 3]; m], ..self.clone() }
    }
    pub fn has_tolerance(&self) -> bool {
        self.tol_anchors.iter().chain(&self.tol_attachments).any(|t| t.iter().any(|&x| x > 0.0))
    }
    pub fn m(&self) -> usize {
        self.anchors.len()
    }
    pub fn n(&self) -> usize {
        self.kind.n()
    }
}

/// What the robot must do: tension limits per cable and the required wrench box.
#[derive(Clone, Debug)]
pub struct Requirements {
    pub tau_min: Vec<f64>,
    pub tau_max: Vec<f64>,
    pub f_min: Vec<f64>,
    pub f_max: Vec<f64>,
}

impl Requirements {
    /// Vertex `y` of the wrench box: bit i set means component i at its maximum.
    pub fn wrench_vertex(&self, y: usize, out: &mut [f64]) {
        for i in 0..self.f_min.len() {
            out[i] = if (y >> i) & 1 == 1 { self.f_max[i] } else { self.f_min[i] };
        }
    }
    /// Number of distinct vertices to test: components with min == max contribute one.
    pub fn vertex_count(&self) -> usize {
        1 << self.f_min.len()
    }
    /// Number of vertices that are not duplicates.
    pub fn distinct_vertex_count(&self) -> usize {
        1 << self.f_min.iter().zip(&self.f_max).filter(|(a, b)| a != b).count()
    }
    /// True when vertex y duplicates a lower-numbered vertex (a degenerate component set to max).
    pub fn vertex_is_duplicate(&self, y: usize) -> bool {
        (0..self.f_min.len()).any(|i| (y >> i) & 1 == 1 && self.f_min[i] == self.f_max[i])
    }
}

/// A box of poses, n coordinates used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseBox {
    pub n: usize,
    pub lo: [f64; MAXN],
    pub hi: [f64; MAXN],
}

impl PoseBox {
    /// This box with its first `npos` coordinates (the position part) taken from `other`.
    pub fn with_position_of(&self, other: &PoseBox, npos: usize) -> PoseBox {
        let mut b = *self;
        b.lo[..npos].copy_from_slice(&other.lo[..npos]);
        b.hi[..npos].copy_from_slice(&other.hi[..npos]);
        b
    }

    /// The box with coordinates `from..n` fixed at their midpoints.
    pub fn fixed_at_mid_from(&self, from: usize) -> PoseBox {
        let mut b = *self;
        let mid = self.mid();
        for k in from..self.n {
            b.lo[k] = mid[k];
            b.hi[k] = mid[k];
        }
        b
    }

    pub fn new(lo: &[f64], hi: &[f64]) -> PoseBox {
        let n = lo.len();
        let mut b = PoseBox { n, lo: [0.0; MAXN], hi: [0.0; MAXN] };
        b.lo[..n].copy_from_slice(lo);
        b.hi[..n].copy_from_slice(hi);
        b
    }
    pub fn point(x: &[f64]) -> PoseBox {
        PoseBox::new(x, x)
    }
    pub fn width(&self, k: usize) -> f64 {
        self.hi[k] - self.lo[k]
    }
    /// Whether the point x (its first n coordinates) lies in the closed box.
    pub fn contains(&self, x: &[f64; MAXN]) -> bool {
        (0..self.n).all(|k| self.lo[k] <= x[k] && x[k] <= self.hi[k])
    }
    pub fn mid(&self) -> [f64; MAXN] {
        let mut m = [0.0; MAXN];
        for k in 0..self.n {
            m[k] = (0.5 * (self.lo[k] + self.hi[k])).clamp(self.lo[k], self.hi[k]);
        }
        m
    }
    /// Volume counting only dimensions of positive width (a zero-width orientation is a slice).
    pub fn volume(&self) -> f64 {
        let mut v = 1.0;
        for k in 0..self.n {
            let w = self.width(k);
            if w > 0.0 {
                v *= w;
            }
        }
        v
    }
    /// The two halves when cutting coordinate k at t (lo < t < hi).
    pub fn split(&self, k: usize, t: f64) -> (PoseBox, PoseBox) {
        let mut a = *self;
        let mut b = *self;
        a.hi[k] = t;
        b.lo[k] = t;
        (a, b)
    }
    /// The corners in the coordinates `from..n` where the box has a width, the other coordinates
    /// at their midpoints; the lower corner first, then bit i of the index set meaning the i-th
    /// such coordinate at its maximum.
    pub fn corners_from(&self, from: usize) -> Vec<[f64; MAXN]> {
        let free: Vec<usize> = (from..self.n).filter(|&k| self.width(k) > 0.0).collect();
        let mid = self.mid();
        (0..1usize << free.len())
            .map(|c| {
                let mut x = mid;
                for (bit, &k) in free.iter().enumerate() {
                    x[k] = if (c >> bit) & 1 == 1 { self.hi[k] } else { self.lo[k] };
                }
                x
            })
            .collect()
    }
    /// Corner c: bit k set means coordinate k at its maximum.
    pub fn corner(&self, c: usize) -> [f64; MAXN] {
        let mut x = [0.0; MAXN];
        for k in 0..self.n {
            x[k] = if (c >> k) & 1 == 1 { self.hi[k] } else { self.lo[k] };
        }
        x
    }
    /// A small box of half-width h_k around x, clipped to self.
    pub fn around(&self, x: &[f64], h: &[f64]) -> PoseBox {
        let mut b = *self;
        for k in 0..self.n {
            b.lo[k] = (x[k] - h[k]).max(self.lo[k]);
            b.hi[k] = (x[k] + h[k]).min(self.hi[k]);
        }
        b
    }
}

/// The whole problem handed to the core.
#[derive(Clone, Debug)]
pub struct Problem {
    pub robot: Robot,
    pub req: Requirements,
    pub workspace: PoseBox,
}
