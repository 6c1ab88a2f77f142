//! The only PyO3 code: converts plain Python values (the dict of `Problem.core_args()`) to the
//! core's types, runs the core with the GIL released, and returns plain dicts and lists (boxes
//! as numpy arrays of shape (k, 2, n), box i being [min, max]: maps hold millions). The
//! Python package `solver` wraps these into pydantic results; users never import `solver._core`.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};

mod clearance;

use std::sync::Arc;

use wfw_core::boxtest::Hint;
use wfw_core::meanvalue::GEO_PARAMS;
use wfw_core::paver::{Bisection, Config, Mode, Parts, Pending, Progress, Status};
use wfw_core::robot::{Kind, PoseBox, Problem, Requirements, Robot};

fn item<'py, T: FromPyObjectOwned<'py>>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<T> {
    match d.get_item(key)? {
        Some(v) => v.extract::<T>().map_err(|e| PyValueError::new_err(format!("core argument {key}: {}", Into::<PyErr>::into(e)))),
        None => Err(PyValueError::new_err(format!("core argument {key} is missing"))),
    }
}

fn problem_from(d: &Bound<'_, PyDict>) -> PyResult<Problem> {
    let kind: String = item(d, "kind")?;
    let kind = Kind::parse(&kind).ok_or_else(|| PyValueError::new_err(format!("unknown robot kind {kind}")))?;
    let anchors: Vec<[f64; 3]> = item(d, "anchors")?;
    let attachments: Vec<[f64; 3]> = item(d, "attachments")?;
    let robot = Robot::new(kind, anchors, attachments, item(d, "tol_anchor")?, item(d, "tol_attach")?);
    let req = Requirements { tau_min: item(d, "tau_min")?, tau_max: item(d, "tau_max")?, f_min: item(d, "f_min")?, f_max: item(d, "f_max")? };
    let ws_min: Vec<f64> = item(d, "ws_min")?;
    let ws_max: Vec<f64> = item(d, "ws_max")?;
    let m = robot.m();
    let n = kind.n();
    if m > wfw_core::robot::MAXM || m < n || robot.attachments.len() != m || req.tau_min.len() != m {
        return Err(PyValueError::new_err(format!("core supports n <= m <= {} cables with matching attachments and tensions", wfw_core::robot::MAXM)));
    }
    if ws_min.len() != n || ws_max.len() != n || req.f_min.len() != n || req.f_max.len() != n {
        return Err(PyValueError::new_err("core arguments have wrong lengths"));
    }
    Ok(Problem { robot, req, workspace: PoseBox::new(&ws_min, &ws_max) })
}

/// Interval wrench matrix over a pose box: (lower, upper, rho_min, rho_max), n x m lists.
#[pyfunction]
#[pyo3(signature = (problem, box_min, box_max, denominators=true))]
fn wrench_matrix(py: Python<'_>, problem: &Bound<'_, PyDict>, box_min: Vec<f64>, box_max: Vec<f64>, denominators: bool) -> PyResult<Py<PyDict>> {
    let p = problem_from(problem)?;
    let n = p.robot.n();
    if box_min.len() != n || box_max.len() != n {
        return Err(PyValueError::new_err(format!("box must have {n} coordinates")));
    }
    let b = PoseBox::new(&box_min, &box_max);
    let mats = py.detach(|| wfw_core::wrench::box_matrices(&p.robot, &b));
    let mat = if denominators { mats.unit } else { mats.star };
    let m = p.robot.m();
    let lower: Vec<Vec<f64>> = (0..n).map(|r| (0..m).map(|j| mat.w[r][j].lo).collect()).collect();
    let upper: Vec<Vec<f64>> = (0..n).map(|r| (0..m).map(|j| mat.w[r][j].hi).collect()).collect();
    let out = PyDict::new(py);
    out.set_item("lower", lower)?;
    out.set_item("upper", upper)?;
    out.set_item("length_min", (0..m).map(|j| mat.rho[j].lo).collect::<Vec<_>>())?;
    out.set_item("length_max", (0..m).map(|j| mat.rho[j].hi).collect::<Vec<_>>())?;
    Ok(out.unbind())
}

/// Float wrench matrix W(x) and cable lengths at one pose (nominal geometry).
#[pyfunction]
fn point_matrix(py: Python<'_>, problem: &Bound<'_, PyDict>, pose: Vec<f64>) -> PyResult<Py<PyDict>> {
    let p = problem_from(problem)?;
    let n = p.robot.n();
    if pose.len() != n {
        return Err(PyValueError::new_err(format!("pose must have {n} coordinates")));
    }
    let (w, rho) = wfw_core::wrench::point_matrix(&p.robot, &pose);
    let m = p.robot.m();
    let out = PyDict::new(py);
    out.set_item("w", (0..n).map(|r| w[r][..m].to_vec()).collect::<Vec<_>>())?;
    out.set_item("lengths", rho[..m].to_vec())?;
    Ok(out.unbind())
}

/// The exact point test at one pose: {feasible, lengths, vertices: [{wrench, feasible, tensions}]}.
#[pyfunction]
fn point_check(py: Python<'_>, problem: &Bound<'_, PyDict>, pose: Vec<f64>) -> PyResult<Py<PyDict>> {
    let p = problem_from(problem)?;
    let n = p.robot.n();
    if pose.len() != n {
        return Err(PyValueError::new_err(format!("pose must have {n} coordinates")));
    }
    let r = py.detach(|| wfw_core::point::point_check(&p.robot, &p.req, &pose, false));
    let out = PyDict::new(py);
    out.set_item("feasible", r.feasible)?;
    out.set_item("lengths", r.lengths)?;
    let verts = PyList::empty(py);
    for v in r.vertices {
        let d = PyDict::new(py);
        d.set_item("wrench", v.wrench)?;
        d.set_item("feasible", v.feasible)?;
        d.set_item("tensions", v.tensions)?;
        verts.append(d)?;
    }
    out.set_item("vertices", verts)?;
    Ok(out.unbind())
}

/// The bisection rule named by the Python API.
fn bisection_of(name: &str) -> PyResult<Bisection> {
    match name {
        "largest" => Ok(Bisection::LargestScaled),
        "round-robin" => Ok(Bisection::RoundRobin),
        _ => Err(PyValueError::new_err(format!("unknown bisection rule {name}"))),
    }
}

/// A run's status as the Python API names it.
fn status_name(status: Status) -> &'static str {
    match status {
        Status::Complete => "complete",
        Status::TimeLimit => "time_limit",
        Status::BoxLimit => "box_limit",
        Status::Cancelled => "cancelled",
    }
}

/// Calls the Python `progress` callback (if any) with a dict of `pr`, taking the GIL for it: true
/// asks the run to stop. A callback that raises stops the run too; its error is kept in `error`
/// for the caller to raise once the run has returned.
fn report_progress(progress: &Option<Py<PyAny>>, pr: &Progress, error: &mut Option<PyErr>) -> bool {
    let Some(f) = progress.as_ref() else { return false };
    Python::attach(|py| {
        let d = PyDict::new(py);
        let fill = || -> PyResult<bool> {
            d.set_item("boxes", pr.boxes)?;
            d.set_item("inside", pr.inside)?;
            d.set_item("outside", pr.outside)?;
            d.set_item("undecided", pr.undecided)?;
            d.set_item("pending", pr.pending)?;
            d.set_item("volume_decided", pr.volume_decided)?;
            d.set_item("seconds", pr.seconds)?;
            f.call1(py, (d.clone(),))?.is_truthy(py)
        };
        fill().unwrap_or_else(|err| {
            *error = Some(err);
            true
        })
    })
}

fn boxes_from(list: Option<Vec<(Vec<f64>, Vec<f64>)>>, n: usize) -> PyResult<Option<Vec<PoseBox>>> {
    let Some(list) = list else { return Ok(None) };
    let mut out = Vec::with_capacity(list.len());
    for (lo, hi) in list {
        if lo.len() != n || hi.len() != n {
            return Err(PyValueError::new_err(format!("every start box must have {n} coordinates")));
        }
        out.push(PoseBox::new(&lo, &hi));
    }
    Ok(Some(out))
}

/// Boxes as a numpy array of shape (k, 2, n), box i being [min, max], of n-coordinate boxes:
/// one buffer, no Python object per box.
fn box_array<'py>(py: Python<'py>, boxes: &[PoseBox], n: usize) -> PyResult<Bound<'py, PyAny>> {
    let bytes = PyBytes::new_with(py, boxes.len() * 2 * n * 8, |buf| {
        let values = boxes.iter().flat_map(|b| b.lo[..n].iter().chain(&b.hi[..n]));
        for (chunk, v) in buf.chunks_exact_mut(8).zip(values) {
            chunk.copy_from_slice(&v.to_ne_bytes());
        }
        Ok(())
    })?;
    py.import("numpy")?.getattr("frombuffer")?.call1((bytes, "float64"))?.call_method1("reshape", (boxes.len(), 2, n))
}

/// Floats as a numpy array of the given shape (one buffer).
fn f64_array<'py>(py: Python<'py>, values: &[f64], shape: Vec<usize>) -> PyResult<Bound<'py, PyAny>> {
    let bytes = PyBytes::new_with(py, values.len() * 8, |buf| {
        for (chunk, v) in buf.chunks_exact_mut(8).zip(values) {
            chunk.copy_from_slice(&v.to_ne_bytes());
        }
        Ok(())
    })?;
    py.import("numpy")?.getattr("frombuffer")?.call1((bytes, "float64"))?.call_method1("reshape", (pyo3::types::PyTuple::new(py, shape)?,))
}

/// Any array-like as flat float64 values (C order), through numpy's own conversion.
fn f64_values(obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let np = obj.py().import("numpy")?;
    let a = np.getattr("ascontiguousarray")?.call1((obj, "float64"))?;
    let bytes: Vec<u8> = a.call_method0("tobytes")?.extract()?;
    Ok(bytes.chunks_exact(8).map(|c| f64::from_ne_bytes(c.try_into().unwrap())).collect())
}

/// Floats per hint in a pending state: presence flags and values of every field of `Hint`.
const HINT_LEN: usize = 30;
const MAXN: usize = wfw_core::robot::MAXN;

fn opt_vec(out: &mut Vec<f64>, v: &Option<[f64; MAXN]>) {
    out.push(if v.is_some() { 1.0 } else { 0.0 });
    out.extend_from_slice(&v.unwrap_or([0.0; MAXN]));
}

fn hint_encode(h: &Hint, out: &mut Vec<f64>) {
    let opt = |v: Option<f64>| [if v.is_some() { 1.0 } else { 0.0 }, v.unwrap_or(0.0)];
    out.extend(opt(h.basis.map(|b| b as f64)));
    out.extend(opt(h.vertex.map(|v| v as f64)));
    opt_vec(out, &h.g);
    out.extend(opt(h.last_dim.map(|v| v as f64)));
    out.push(h.midpoint_fails as u8 as f64);
    out.push(h.midpoint_passes as u8 as f64);
    out.push(h.depth as f64);
    opt_vec(out, &h.passed_at);
    opt_vec(out, &h.failed_at);
}

fn hint_decode(v: &[f64]) -> Hint {
    let arr = |i: usize| -> Option<[f64; MAXN]> { (v[i] != 0.0).then(|| v[i + 1..i + 1 + MAXN].try_into().unwrap()) };
    Hint {
        basis: (v[0] != 0.0).then_some(v[1] as u32),
        vertex: (v[2] != 0.0).then_some(v[3] as usize),
        g: arr(4),
        last_dim: (v[11] != 0.0).then_some(v[12] as usize),
        midpoint_fails: v[13] != 0.0,
        midpoint_passes: v[14] != 0.0,
        depth: v[15] as u32,
        passed_at: arr(16),
        failed_at: arr(23),
    }
}

fn pose_box(v: &[f64], n: usize) -> PoseBox {
    PoseBox::new(&v[..n], &v[n..2 * n])
}

/// A pending state (see `pending_dict`) back into the core's pending boxes.
fn pending_from(d: &Bound<'_, PyDict>, n: usize) -> PyResult<Vec<Pending>> {
    let get = |k: &str| -> PyResult<Vec<f64>> {
        match d.get_item(k)? {
            Some(v) => f64_values(&v),
            None => Err(PyValueError::new_err(format!("pending state: {k} is missing"))),
        }
    };
    let (boxes, hints, offsets, part_boxes, part_hints) = (get("boxes")?, get("hints")?, get("offsets")?, get("part_boxes")?, get("part_hints")?);
    let k = boxes.len() / (2 * n);
    // A state saved before searches could stop midway has none stopped.
    let searching = if d.contains("searching")? { get("searching")? } else { vec![0.0; k] };
    let parts_n = part_boxes.len() / (2 * n);
    let bad = boxes.len() != k * 2 * n
        || hints.len() != k * HINT_LEN
        || offsets.len() != k + 1
        || searching.len() != k
        || searching.iter().any(|&s| s != 0.0 && s != 1.0)
        || part_hints.len() != parts_n * HINT_LEN
        || offsets.first().is_some_and(|&o| o != 0.0)
        || offsets.windows(2).any(|w| !(w[0] <= w[1]))
        || offsets.last().is_some_and(|&o| o != parts_n as f64)
        || boxes.iter().chain(&part_boxes).any(|v| !v.is_finite());
    if bad {
        return Err(PyValueError::new_err(format!("pending state: inconsistent arrays for {n} coordinates")));
    }
    let part = |j: usize| (pose_box(&part_boxes[j * 2 * n..(j + 1) * 2 * n], n), hint_decode(&part_hints[j * HINT_LEN..(j + 1) * HINT_LEN]));
    if (0..k).any(|i| searching[i] != 0.0 && offsets[i + 1] <= offsets[i]) {
        return Err(PyValueError::new_err("pending state: a box in mid-search (searching) has no orientation parts"));
    }
    Ok((0..k)
        .map(|i| {
            let (a, b) = (offsets[i] as usize, offsets[i + 1] as usize);
            let parts: Option<Arc<Parts>> = (b > a).then(|| Arc::new((a..b).map(part).collect()));
            (pose_box(&boxes[i * 2 * n..(i + 1) * 2 * n], n), hint_decode(&hints[i * HINT_LEN..(i + 1) * HINT_LEN]), parts, searching[i] != 0.0)
        })
        .collect())
}

/// Pending boxes as plain arrays: ``boxes`` (k, 2, n), ``hints`` (k, HINT_LEN), ``offsets``
/// (k + 1: box i's orientation parts are rows offsets[i]..offsets[i+1] of) ``part_boxes``
/// (P, 2, n) and ``part_hints`` (P, HINT_LEN); ``searching`` (k: 1.0 for a box whose orientation
/// search the work budget or the time limit stopped midway, its parts then its own, next first:
/// `paver::Pending`).
fn pending_dict<'py>(py: Python<'py>, pending: &[Pending], n: usize) -> PyResult<Bound<'py, PyDict>> {
    let (mut boxes, mut hints, mut offsets, mut part_boxes, mut part_hints) = (vec![], vec![], vec![0.0], vec![], vec![]);
    let mut searching = vec![];
    let mut count = 0usize;
    for (b, h, parts, s) in pending {
        searching.push(*s as u8 as f64);
        boxes.extend_from_slice(&b.lo[..n]);
        boxes.extend_from_slice(&b.hi[..n]);
        hint_encode(h, &mut hints);
        for (pb, ph) in parts.as_deref().map_or(&[][..], |v| &v[..]) {
            part_boxes.extend_from_slice(&pb.lo[..n]);
            part_boxes.extend_from_slice(&pb.hi[..n]);
            hint_encode(ph, &mut part_hints);
            count += 1;
        }
        offsets.push(count as f64);
    }
    let d = PyDict::new(py);
    d.set_item("boxes", f64_array(py, &boxes, vec![pending.len(), 2, n])?)?;
    d.set_item("hints", f64_array(py, &hints, vec![pending.len(), HINT_LEN])?)?;
    d.set_item("offsets", f64_array(py, &offsets, vec![pending.len() + 1])?)?;
    d.set_item("part_boxes", f64_array(py, &part_boxes, vec![count, 2, n])?)?;
    d.set_item("part_hints", f64_array(py, &part_hints, vec![count, HINT_LEN])?)?;
    d.set_item("searching", f64_array(py, &searching, vec![pending.len()])?)?;
    Ok(d)
}

/// Branch and prune over the workspace (or the given start boxes). `mode` is "verify" (Fig. 5),
/// "map" (Fig. 4) or "orient" (Fig. 6, total orientation).
/// `progress(dict) -> bool` is called between batches with the GIL held; True stops the run.
/// `pending` (a state from an earlier run's result) replaces `start`; `keep_pending` returns the
/// boxes still pending when the run stopped as `pending` instead of counting them undecided.
/// `batch` replaces the core's boxes per round (`Config::batch`): the box budget is checked
/// between rounds. Outcomes do not depend on it (only which box a `false` names does).
/// `max_work` is a budget of the core's `paver::work` (LPs and box tests), checked between rounds
/// and within a position box's orientation search (`Config::max_work`).
#[pyfunction]
#[pyo3(signature = (problem, eps, mode="verify", start=None, max_boxes=None, time_limit=None, threads=0,
                    bisection="largest", one_shot=true, check_corners=true, progress=None,
                    flip_rohn_for_testing=false, pending=None, keep_pending=false, geometry_splits=None,
                    batch=None, max_work=None))]
#[allow(clippy::too_many_arguments)]
fn pave(
    py: Python<'_>,
    problem: &Bound<'_, PyDict>,
    eps: Vec<f64>,
    mode: &str,
    start: Option<Vec<(Vec<f64>, Vec<f64>)>>,
    max_boxes: Option<u64>,
    time_limit: Option<f64>,
    threads: usize,
    bisection: &str,
    one_shot: bool,
    check_corners: bool,
    progress: Option<Py<PyAny>>,
    flip_rohn_for_testing: bool,
    pending: Option<Bound<'_, PyDict>>,
    keep_pending: bool,
    geometry_splits: Option<u32>,
    batch: Option<usize>,
    max_work: Option<u64>,
) -> PyResult<Py<PyDict>> {
    let p = problem_from(problem)?;
    let n = p.robot.n();
    if eps.len() != n || eps.iter().any(|e| !(*e > 0.0)) {
        return Err(PyValueError::new_err(format!("eps must be {n} positive numbers")));
    }
    let mode = match mode {
        "verify" => Mode::Verify,
        "map" => Mode::Map,
        "orient" => Mode::Orient,
        _ => return Err(PyValueError::new_err(format!("unknown mode {mode}"))),
    };
    let mut e = [0.0; wfw_core::robot::MAXN];
    e[..n].copy_from_slice(&eps);
    let mut cfg = Config::new(e, mode);
    cfg.max_boxes = max_boxes;
    cfg.max_work = max_work;
    cfg.time_limit = time_limit;
    cfg.threads = threads;
    cfg.one_shot = one_shot;
    cfg.check_corners = check_corners;
    cfg.flip_for_testing = flip_rohn_for_testing;
    if let Some(k) = geometry_splits {
        cfg.geometry_splits = k;
    }
    if let Some(b) = batch {
        if b == 0 {
            return Err(PyValueError::new_err("batch must be at least 1"));
        }
        cfg.batch = b;
    }
    cfg.bisection = bisection_of(bisection)?;
    let start: Vec<Pending> = match pending {
        Some(d) => pending_from(&d, n)?,
        None => boxes_from(start, n)?.unwrap_or_else(|| vec![p.workspace]).into_iter().map(|b| (b, Hint::default(), None, false)).collect(),
    };
    let mut callback_error: Option<PyErr> = None;
    let r = py.detach(|| {
        let mut cb = |pr: &Progress| report_progress(&progress, pr, &mut callback_error);
        wfw_core::paver::pave_pending(&p, start, &cfg, &mut cb, keep_pending)
    });
    let (r, kept) = r;
    if let Some(err) = callback_error {
        return Err(err);
    }
    let out = PyDict::new(py);
    out.set_item("status", status_name(r.status))?;
    out.set_item("inside", box_array(py, &r.inside, n)?)?;
    out.set_item("outside", box_array(py, &r.outside, n)?)?;
    out.set_item("undecided", box_array(py, &r.undecided, n)?)?;
    if let Some(w) = r.witness {
        let d = PyDict::new(py);
        d.set_item("min", w.bx.lo[..n].to_vec())?;
        d.set_item("max", w.bx.hi[..n].to_vec())?;
        d.set_item("pose", w.pose[..n].to_vec())?;
        let mut f = vec![0.0; n];
        p.req.wrench_vertex(w.vertex, &mut f);
        d.set_item("wrench", f)?;
        d.set_item("direction", w.g[..n].to_vec())?;
        out.set_item("witness", d)?;
    } else {
        out.set_item("witness", py.None())?;
    }
    out.set_item("boxes", r.boxes)?;
    out.set_item("lps", r.lps)?;
    out.set_item("bisections", r.bisections)?;
    out.set_item("n_inside", r.n_inside)?;
    out.set_item("n_outside", r.n_outside)?;
    out.set_item("seconds", r.seconds)?;
    out.set_item("threads", r.threads)?;
    out.set_item("volume_inside", r.volume_inside)?;
    out.set_item("volume_outside", r.volume_outside)?;
    out.set_item("volume_undecided", r.volume_undecided)?;
    out.set_item("volume_total", r.volume_total)?;
    // Geometry splits by parameter, named by the problem file's fields: "anchors[3].z".
    let splits = PyDict::new(py);
    let np = p.robot.kind.npos();
    for (g, &count) in r.geometry_splits.iter().enumerate().filter(|(_, c)| **c > 0) {
        let (i, s) = (g / GEO_PARAMS, g % GEO_PARAMS);
        let (field, c) = if s < np { ("anchors", s) } else { ("attachments", s - np) };
        splits.set_item(format!("{field}[{i}].{}", ["x", "y", "z"][c]), count)?;
    }
    out.set_item("geometry_splits", splits)?;
    out.set_item("geometry_proven", r.geometry_proven)?;
    if keep_pending {
        out.set_item("pending", pending_dict(py, &kept, n)?)?;
    }
    Ok(out.unbind())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(wrench_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(point_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(point_check, m)?)?;
    m.add_function(wrap_pyfunction!(pave, m)?)?;
    m.add_function(wrap_pyfunction!(clearance::clearance_pave, m)?)?;
    m.add_function(wrap_pyfunction!(clearance::clearance_at, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // Checked when a problem is loaded (solver.problem.MAX_CABLES), so a run never meets it.
    m.add("MAX_CABLES", wfw_core::robot::MAXM)?;
    // A box test's share of `max_work`, in LPs (solver/distributed.py shares a box budget by it).
    m.add("BOX_WORK", wfw_core::paver::BOX_WORK)?;
    Ok(())
}
