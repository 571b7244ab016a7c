//! `clairvoyant_bound`: one episode's robot trajectory optimised offline (`src/follow/bound.rs`).

use super::*;

/// The finite values of an array of the shape `dims` (`None`: any length there), and that shape.
fn finite_values(
    obj: &Bound<'_, PyAny>,
    what: &str,
    dims: &[Option<usize>],
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let array = real_array(obj, what)?;
    let shape = array.shape().to_vec();
    let fits = shape.len() == dims.len()
        && shape
            .iter()
            .zip(dims)
            .all(|(s, d)| d.is_none_or(|d| d == *s));
    if !fits {
        let want: Vec<String> = dims
            .iter()
            .map(|d| d.map_or("N".into(), |d| d.to_string()))
            .collect();
        return Err(PyValueError::new_err(format!(
            "{what} must have shape ({}), got {shape:?}",
            want.join(", ")
        )));
    }
    let data = owned(&array)?;
    if data.iter().any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{what} contains NaN or infinite values"
        )));
    }
    Ok((data, shape))
}

/// The ground positions of an `(n, 2)` array.
fn points(obj: &Bound<'_, PyAny>, what: &str, n: usize) -> PyResult<Vec<Point2<f64>>> {
    let (data, _) = finite_values(obj, what, &[Some(n), Some(2)])?;
    Ok(data
        .chunks_exact(2)
        .map(|p| Point2::new(p[0], p[1]))
        .collect())
}

/// The clairvoyant bound of one episode: `init`'s commands `(N, 2)` improved offline, window
/// by window, with everyone's whole future known (`hips` `(N, 2)` and `headings` `(N,)` of the
/// person followed after each step, each of `others` `(N, 2)`), scored as the studies score an
/// episode (LBGP's reward against `bearing_deg`, a collision closer than `collision` m ending
/// it with `penalty`, farther than `end` m ending it), except that a collision is forbidden and
/// ending too far away scores -1 for each step left. Returns the executed commands `(N, 2)` and
/// that objective, never below `init`'s. Deterministic; releases the GIL.
#[pyfunction]
#[pyo3(signature = (drive, start, hips, headings, others, init, *, bearing_deg, collision, end, penalty, seed = 0))]
#[allow(clippy::too_many_arguments)]
pub(super) fn clairvoyant_bound<'py>(
    py: Python<'py>,
    drive: PyRef<'_, PyDiffDrive>,
    start: &Bound<'_, PyAny>,
    hips: &Bound<'_, PyAny>,
    headings: &Bound<'_, PyAny>,
    others: Vec<Bound<'_, PyAny>>,
    init: &Bound<'_, PyAny>,
    bearing_deg: f64,
    collision: f64,
    end: f64,
    penalty: f64,
    seed: u64,
) -> PyResult<(Bound<'py, PyArray2<f64>>, f64)> {
    let start = state_arg(start)?;
    let (commands, shape) = finite_values(init, "init", &[None, Some(2)])?;
    let n = shape[0];
    let hips = points(hips, "hips", n)?;
    let (heads, _) = finite_values(headings, "headings", &[Some(n)])?;
    let mut tracks = Vec::with_capacity(others.len());
    for (i, o) in others.iter().enumerate() {
        tracks.push(points(o, &format!("others[{i}]"), n)?);
    }
    for (what, v) in [
        ("bearing_deg", bearing_deg),
        ("collision", collision),
        ("end", end),
        ("penalty", penalty),
    ] {
        follow::within(what, v, -follow::bounds::DISTANCE, follow::bounds::DISTANCE)
            .map_err(follow_err)?;
    }
    let init: Vec<follow::Command> = commands
        .chunks_exact(2)
        .map(|c| follow::Command::new(c[0], c[1]))
        .collect();
    let rules = follow::Rules {
        bearing_deg,
        collision,
        end,
        penalty,
    };
    let config = follow::BoundConfig {
        seed,
        ..follow::BoundConfig::DEFAULT
    };
    let drive = drive.inner;
    let (out, total) = py
        .detach(|| {
            let truth = follow::Truth {
                hips: &hips,
                headings: &heads,
                others: &tracks,
            };
            follow::bound::optimise(&drive, &config, &rules, start, &truth, &init)
        })
        .map_err(follow_err)?;
    let rows: Vec<Vec<f64>> = out.iter().map(|c| vec![c.v, c.omega]).collect();
    let array = PyArray2::from_vec2(py, &rows).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok((array, total))
}
