//! The clearance pass and the clearance point test (wfw_core::clearance, clearance_pave) for
//! Python: the requirements come as a dict (`solver.clearance.core_spec`), answers as dicts.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use wfw_core::clearance::{at_pose, Clearance, Other, PointDistance, Spec};
use wfw_core::paver::{Config, Mode, Progress, Status};
use wfw_core::robot::{Problem, MAXN};

use crate::{bisection_of, box_array, boxes_from, item, problem_from, report_progress, status_name};

fn spec_from(d: &Bound<'_, PyDict>, p: &Problem) -> PyResult<Clearance> {
    let spec = Spec {
        cables: item(d, "cables")?,
        platform: item(d, "platform")?,
        exempt_cables: item(d, "exempt_cables")?,
        exempt_platform: item(d, "exempt_platform")?,
        body: item(d, "body")?,
    };
    if spec.body.as_ref().is_some_and(|b| b.is_empty() || b.len() > wfw_core::clearance::MAX_BODY) {
        return Err(PyValueError::new_err(format!("core supports 1 to {} body vertices", wfw_core::clearance::MAX_BODY)));
    }
    Ok(Clearance::new(&p.robot, &spec))
}

/// The checks as (cable, other cable or -1 for the platform body, required distance).
fn checks_list(clr: &Clearance) -> Vec<(usize, i64, f64)> {
    clr.checks
        .iter()
        .map(|c| {
            let other = match c.other {
                Other::Cable(j) => j as i64,
                Other::Body => -1,
            };
            (c.i, other, c.need)
        })
        .collect()
}

fn distance_dict<'py>(py: Python<'py>, d: &PointDistance) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("distance", d.distance)?;
    out.set_item("lower", d.lower)?;
    out.set_item("upper", d.upper)?;
    out.set_item("exempt", d.exempt)?;
    out.set_item("violated", d.violated)?;
    out.set_item("points", d.points.iter().map(|p| p.to_vec()).collect::<Vec<_>>())?;
    Ok(out)
}

/// Every clearance check at one pose (nominal geometry): {checks, distances}.
#[pyfunction]
pub fn clearance_at(py: Python<'_>, problem: &Bound<'_, PyDict>, clearance: &Bound<'_, PyDict>, pose: Vec<f64>) -> PyResult<Py<PyDict>> {
    let p = problem_from(problem)?;
    let clr = spec_from(clearance, &p)?;
    if pose.len() != p.robot.n() {
        return Err(PyValueError::new_err(format!("pose must have {} coordinates", p.robot.n())));
    }
    let ds = py.detach(|| at_pose(&p.robot, &clr, &pose));
    let out = PyDict::new(py);
    out.set_item("checks", checks_list(&clr))?;
    let list = PyList::empty(py);
    for d in &ds {
        list.append(distance_dict(py, d)?)?;
    }
    out.set_item("distances", list)?;
    Ok(out.unbind())
}

/// The clearance pass over the workspace (or `start`): "verify" stops at the first witness, "map"
/// classifies boxes into clear, violated and undecided.
#[pyfunction]
#[pyo3(signature = (problem, clearance, eps, mode="verify", start=None, max_boxes=None, time_limit=None, threads=0,
                    bisection="largest", progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn clearance_pave(
    py: Python<'_>,
    problem: &Bound<'_, PyDict>,
    clearance: &Bound<'_, PyDict>,
    eps: Vec<f64>,
    mode: &str,
    start: Option<Vec<(Vec<f64>, Vec<f64>)>>,
    max_boxes: Option<u64>,
    time_limit: Option<f64>,
    threads: usize,
    bisection: &str,
    progress: Option<Py<PyAny>>,
) -> PyResult<Py<PyDict>> {
    let p = problem_from(problem)?;
    let clr = spec_from(clearance, &p)?;
    let n = p.robot.n();
    if eps.len() != n || eps.iter().any(|e| !(*e > 0.0)) {
        return Err(PyValueError::new_err(format!("eps must be {n} positive numbers")));
    }
    let mode = match mode {
        "verify" => Mode::Verify,
        "map" => Mode::Map,
        _ => return Err(PyValueError::new_err(format!("unknown clearance mode {mode}"))),
    };
    let mut e = [0.0; MAXN];
    e[..n].copy_from_slice(&eps);
    let mut cfg = Config::new(e, mode);
    cfg.max_boxes = max_boxes;
    cfg.time_limit = time_limit;
    cfg.threads = threads;
    cfg.bisection = bisection_of(bisection)?;
    let start = boxes_from(start, n)?.unwrap_or_else(|| vec![p.workspace]);
    let mut callback_error: Option<PyErr> = None;
    let r = py.detach(|| {
        let mut cb = |pr: &Progress| report_progress(&progress, pr, &mut callback_error);
        wfw_core::clearance_pave::pave(&p, &clr, start, &cfg, &mut cb)
    });
    if let Some(err) = callback_error {
        return Err(err);
    }
    let out = PyDict::new(py);
    let status = status_name(r.status.unwrap_or(Status::Complete));
    out.set_item("status", status)?;
    out.set_item("checks", checks_list(&clr))?;
    out.set_item("clear", box_array(py, &r.clear, n)?)?;
    let violated: Vec<_> = r.violated.iter().map(|(b, _)| *b).collect();
    out.set_item("violated", box_array(py, &violated, n)?)?;
    out.set_item("violated_checks", r.violated.iter().map(|(_, c)| *c).collect::<Vec<_>>())?;
    out.set_item("undecided", box_array(py, &r.undecided, n)?)?;
    match &r.witness {
        Some(w) => {
            let d = distance_dict(py, &w.at)?;
            d.set_item("check", w.check)?;
            d.set_item("pose", w.pose[..n].to_vec())?;
            out.set_item("witness", d)?;
        }
        None => out.set_item("witness", py.None())?,
    }
    out.set_item("boxes", r.boxes)?;
    out.set_item("bisections", r.bisections)?;
    out.set_item("n_clear", r.n_clear)?;
    out.set_item("n_violated", r.n_violated)?;
    out.set_item("seconds", r.seconds)?;
    out.set_item("threads", r.threads)?;
    out.set_item("volume_clear", r.volume_clear)?;
    out.set_item("volume_violated", r.volume_violated)?;
    out.set_item("volume_undecided", r.volume_undecided)?;
    out.set_item("volume_total", r.volume_total)?;
    Ok(out.unbind())
}
