//! The only PyO3 code: converts plain Python values (the dict of `Problem.core_args()`) to the
//! core's types, runs the core with the GIL released, and returns plain dicts and lists (boxes
//! as numpy arrays of shape (k, 2, n), box i being [min, max]: maps hold millions). The
//! Python package `solver` wraps these into pydantic results; users never import `solver._core`.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};

mod clearance;

use wfw_core::paver::{Bisection, Config, Mode, Progress, Status};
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
    let robot = Robot { kind, anchors, attachments, tol_anchor: item(d, "tol_anchor")?, tol_attach: item(d, "tol_attach")? };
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

/// Branch and prune over the workspace (or the given start boxes). `mode` is "verify" (Fig. 5),
/// "map" (Fig. 4) or "orient" (Fig. 6, total orientation).
/// `progress(dict) -> bool` is called between batches with the GIL held; True stops the run.
#[pyfunction]
#[pyo3(signature = (problem, eps, mode="verify", start=None, max_boxes=None, time_limit=None, threads=0,
                    bisection="largest", one_shot=true, check_corners=true, progress=None,
                    flip_rohn_for_testing=false))]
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
    cfg.time_limit = time_limit;
    cfg.threads = threads;
    cfg.one_shot = one_shot;
    cfg.check_corners = check_corners;
    cfg.flip_for_testing = flip_rohn_for_testing;
    cfg.bisection = match bisection {
        "largest" => Bisection::LargestScaled,
        "round-robin" => Bisection::RoundRobin,
        _ => return Err(PyValueError::new_err(format!("unknown bisection rule {bisection}"))),
    };
    let start = boxes_from(start, n)?.unwrap_or_else(|| vec![p.workspace]);
    let mut callback_error: Option<PyErr> = None;
    let r = py.detach(|| {
        let mut cb = |pr: &Progress| -> bool {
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
                    let out = f.call1(py, (d.clone(),))?;
                    out.is_truthy(py)
                };
                match fill() {
                    Ok(stop) => stop,
                    Err(err) => {
                        callback_error = Some(err);
                        true
                    }
                }
            })
        };
        wfw_core::paver::pave(&p, start, &cfg, &mut cb)
    });
    if let Some(err) = callback_error {
        return Err(err);
    }
    let out = PyDict::new(py);
    out.set_item(
        "status",
        match r.status {
            Status::Complete => "complete",
            Status::TimeLimit => "time_limit",
            Status::BoxLimit => "box_limit",
            Status::Cancelled => "cancelled",
        },
    )?;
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
    Ok(())
}
