//! The attachments' rotations (`Rotated`) memoised per thread within one branch-and-prune run.
//!
//! They depend only on a box's orientation coordinates, which the boxes of a run share: a
//! constant-orientation map has a single orientation, and a total-orientation map cuts the same
//! dyadic pieces of the orientation range in every position box. Computing them took 8 to 9 % of
//! the instructions of Fig. 7's map, Fig. 8's and the cube8 frame's.
//!
//! A run is one robot: entries carry the run's number (`new_run`, never reused), so no entry of
//! another problem is ever read. The memo only saves work: a box's rotations are the ones
//! computed for its orientation, the same whatever the thread or the order of the boxes.

use std::cell::RefCell;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::rc::Rc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::robot::{Kind, PoseBox, Robot};
use crate::wrench::Rotated;

static RUNS: AtomicU64 = AtomicU64::new(1);

/// A number for a new run, unique in this process (0 means: no memo).
pub fn new_run() -> u64 {
    RUNS.fetch_add(1, Ordering::Relaxed)
}

/// Beyond this many orientations (maps that bisect the orientation), the memo starts afresh.
const CAPACITY: usize = 1 << 14;

/// The bits of a box's orientation interval(s), and which of the two rotations is meant.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
struct Key {
    at_mid: bool,
    bits: [u64; 6],
}

/// A multiply-rotate hash (as rustc's FxHasher): the keys are a few floats' bits, no adversary.
#[derive(Default)]
struct Fx(u64);

impl Hasher for Fx {
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut b = [0u8; 8];
            b[..chunk.len()].copy_from_slice(chunk);
            self.write_u64(u64::from_le_bytes(b));
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_u8(&mut self, x: u8) {
        self.write_u64(x as u64);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

/// Entries shared, not copied out: a `Rotated` is 1 to 2.5 KB (Fig. 8 at eps 0.05: 185.4 ->
/// 184.1 M instructions; Fig. 7 118.0 -> 117.0 M).
type Memo = HashMap<Key, Rc<Rotated>, BuildHasherDefault<Fx>>;

thread_local! {
    static MEMO: RefCell<(u64, Memo)> = RefCell::new((0, Memo::default()));
}

fn key(kind: Kind, bx: &PoseBox, at_mid: bool) -> Key {
    let mut bits = [0u64; 6];
    for (j, k) in (kind.npos()..kind.n()).enumerate() {
        bits[2 * j] = bx.lo[k].to_bits();
        bits[2 * j + 1] = bx.hi[k].to_bits();
    }
    Key { at_mid, bits }
}

fn memoised(run: u64, key: Key, compute: impl FnOnce() -> Rotated) -> Rc<Rotated> {
    if run == 0 {
        return Rc::new(compute());
    }
    MEMO.with(|memo| {
        let mut memo = memo.borrow_mut();
        if memo.0 != run || memo.1.len() >= CAPACITY {
            memo.1.clear();
            memo.0 = run;
        }
        Rc::clone(memo.1.entry(key).or_insert_with(|| Rc::new(compute())))
    })
}

/// `Rotated::of(robot, bx)`, memoised for run `run`.
pub fn of(robot: &Robot, bx: &PoseBox, run: u64) -> Rc<Rotated> {
    memoised(run, key(robot.kind, bx, false), || Rotated::of(robot, bx))
}

/// `rot.at_mid_orientation(robot, bx)` for `rot = of(robot, bx, run)`, memoised for run `run`.
pub fn at_mid_orientation(robot: &Robot, bx: &PoseBox, rot: &Rotated, run: u64) -> Rc<Rotated> {
    memoised(run, key(robot.kind, bx, true), || rot.at_mid_orientation(robot, bx))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::examples::{cube8, planar};

    fn same(a: &Rotated, b: &Rotated) -> bool {
        format!("{a:?}") == format!("{b:?}")
    }

    /// The memo returns what the rotations compute, for boxes that share an orientation and
    /// boxes that do not, and never another run's entry (a different robot, the same box).
    #[test]
    fn memoised_rotations_are_the_computed_ones_and_never_another_runs() {
        for robot in [planar(0.2, -0.2, 0.0).robot, cube8(0.2, 0.0).robot] {
            let n = robot.n();
            let run = new_run();
            let mut lo = [-0.1; 6];
            let mut hi = [0.1; 6];
            for round in 0..3 {
                // The same orientation at other positions, then a new orientation.
                lo[0] += 0.05;
                hi[0] += 0.05;
                if round == 2 {
                    hi[n - 1] = 0.3;
                }
                let bx = PoseBox::new(&lo[..n], &hi[..n]);
                let rot = Rotated::of(&robot, &bx);
                assert!(same(&of(&robot, &bx, run), &rot));
                assert!(same(&at_mid_orientation(&robot, &bx, &rot, run), &rot.at_mid_orientation(&robot, &bx)));
            }
        }
        // A new run with another robot at the same box reads nothing of the old one.
        let bx = PoseBox::new(&[0.0, 0.0, 0.1], &[0.1, 0.1, 0.2]);
        let (a, b) = (planar(0.2, -0.2, 0.0).robot, planar(0.3, 0.1, 0.0).robot);
        let ra = of(&a, &bx, new_run());
        let rb = of(&b, &bx, new_run());
        assert!(same(&ra, &Rotated::of(&a, &bx)) && same(&rb, &Rotated::of(&b, &bx)));
        assert!(!same(&ra, &rb));
    }
}
