//! The adaptive solver with every region change located (`simulation.switching = "located"`).
//!
//! Dormand-Prince 5(4) on the joint system (plant and controller state), steps free to span
//! samples. A step ends early at
//!
//! * an *event*: the plant's region margin (the scenario's partition at `x`) or the controller's
//!   [`Block::event_margin`] (its plant region at `x`, its reference-model region at `x_m`)
//!   becoming positive. The crossing is located by Illinois regula falsi on the step size (each
//!   trial one DP step from the step's start, to `1e-13` s) and the controller's discrete logic
//!   runs there ([`Block::sample`] with the time since its previous call);
//! * a breakpoint of `r` ([`Signal::next_break`]): a piecewise-constant `r` is held at `r(t+)`
//!   over a step, any other `r` is evaluated at each stage time;
//! * a sample, only while the controller's discrete logic needs one ([`Block::needs_samples`]:
//!   the switch in a PID stage or blending); [`Block::sample`] then runs at the sample.
//!
//! Every other sample is read from the dense output (the 4th-order continuous extension of
//! Hairer, Norsett & Wanner, *Solving ODEs I*, II.6, as in their `DOPRI5`): the trace's record at
//! `t_k` is the controller's output after a [`Block::sample`] on copies of the interpolated
//! state, so that diagnostics (regions, stage, blend) read as at a sample; the copies are then
//! dropped, the discrete logic proper running only at events and needed samples. The last stage
//! of an accepted step is the first of the next (FSAL) unless an event, a breakpoint or a sample
//! changed the discrete state or `r`. Steps (accepted, rejected and the trials of the location)
//! are counted against a budget that ends the run with [`RunStatus::BudgetExhausted`]; more
//! than `simulation.max_crossings` plant region crossings in one sample interval end it with
//! [`RunStatus::Chattering`] (a sliding mode; [`crate::chatter`]).

use nalgebra::SVector;
use pwlctl_core::block::{Block, Continuous};

use super::{
    A, Crossing, E, OutsideState, RunEnd, RunSpec, RunStatus, finite, outside, sample,
    sample_refusal,
};
use crate::chatter::{ChatterReport, CrossingStop, MAX_KEPT_CROSSINGS};
use crate::trace::Recorder;

/// Stage times `c_i` of the Dormand-Prince tableau.
const C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];

/// The coefficients `d_i` of the continuous extension (Hairer's `DOPRI5`, `d1..d7`; `d2 = 0`).
const D: [f64; 7] = [
    -12715105075.0 / 11282082432.0,
    0.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
];

/// The stages and the result of one DP step, in buffers reused across steps.
struct Step<C, const N: usize> {
    kx: Vec<SVector<f64, N>>,
    kc: Vec<C>,
    x1: SVector<f64, N>,
    c1: C,
    err: f64,
}

/// One DP 5(4) step of size `h` from `(t, x, c)`; `k1` is the first stage when known (FSAL).
#[allow(clippy::too_many_arguments)]
fn dp_step<Cs: Continuous<f64>, const N: usize>(
    f: &impl Fn(f64, &SVector<f64, N>, &Cs) -> (SVector<f64, N>, Cs),
    t: f64,
    x: &SVector<f64, N>,
    c: &Cs,
    h: f64,
    k1: Option<(SVector<f64, N>, Cs)>,
    rtol: f64,
    atol: f64,
    st: &mut Step<Cs, N>,
) {
    st.kx.clear();
    st.kc.clear();
    let (a, b) = k1.unwrap_or_else(|| f(t, x, c));
    st.kx.push(a);
    st.kc.push(b);
    for (i, row) in A.iter().enumerate() {
        let mut xs = *x;
        let mut cs = c.clone();
        for (j, &aij) in row.iter().enumerate().take(st.kx.len()) {
            if aij != 0.0 {
                xs += st.kx[j] * (h * aij);
                cs.axpy(h * aij, &st.kc[j]);
            }
        }
        if i == 5 {
            // The last row of A is the 5th-order solution; its derivative is the 7th stage.
            st.x1 = xs;
            st.c1 = cs.clone();
        }
        let (a, b) = f(t + C[i + 1] * h, &xs, &cs);
        st.kx.push(a);
        st.kc.push(b);
    }
    let mut err = SVector::<f64, N>::zeros();
    for (j, &ej) in E.iter().enumerate() {
        err += st.kx[j] * (h * ej);
    }
    let mut s = 0.0;
    for i in 0..N {
        let sc = atol + rtol * x[i].abs().max(st.x1[i].abs());
        s += (err[i] / sc).powi(2);
    }
    st.err = (s / N.max(1) as f64).sqrt();
}

/// The dense output at `theta` in `[0, 1]` of the step `st` of size `h` from `(x, c)`:
/// `y(t + theta h) = y0 + h sum_j w_j(theta) k_j` with, from Hairer's `CONTD5`,
/// `w_j = theta^2 (3 - 2 theta) b_j + theta (1 - theta)^2 [j = 1] - theta^2 (1 - theta) [j = 7]
/// + theta^2 (1 - theta)^2 d_j` (`b_j` the 5th-order weights, `b_7 = 0`).
fn dense<Cs: Continuous<f64>, const N: usize>(
    st: &Step<Cs, N>,
    x: &SVector<f64, N>,
    c: &Cs,
    h: f64,
    theta: f64,
) -> (SVector<f64, N>, Cs) {
    let th = theta;
    let om = 1.0 - th;
    let mut xo = *x;
    let mut co = c.clone();
    for j in 0..7 {
        let b = if j < 6 { A[5][j] } else { 0.0 };
        let mut w = th * th * (3.0 - 2.0 * th) * b + th * th * om * om * D[j];
        if j == 0 {
            w += th * om * om;
        }
        if j == 6 {
            w -= th * th * om;
        }
        if w != 0.0 {
            xo += st.kx[j] * (h * w);
            co.axpy(h * w, &st.kc[j]);
        }
    }
    (xo, co)
}

/// The located adaptive run (see the module docs).
pub(super) fn run_located<B: Block<f64, N>, const N: usize, const L: usize, const H: usize>(
    block: &B,
    spec: &RunSpec<'_, N, L, H>,
    rtol: f64,
    atol: f64,
    (max_steps, max_crossings): (u64, usize),
    rec: &mut impl Recorder,
) -> RunEnd {
    let dt = spec.dt;
    let sig = spec.signal;
    let regions = spec.partition.regions();
    let (mut cont, mut disc) = block.initial();
    let mut x = spec.x0;
    let mut crossings = Vec::new();
    let mut chatter = ChatterReport::default();
    // Crossings in the current sample interval: (its index, how many).
    let mut crossed = (0u64, 0usize);
    let end = |status, crossings, chatter| RunEnd {
        status,
        crossings,
        refusal: None,
        events: Vec::new(),
        chatter,
    };
    // A refused discrete update names the state in no region; a refused update leaves `disc`
    // as it was, so its regions are those of the last update (none before the first).
    let stop_of = |e: pwlctl_core::StepError,
                   (cont, disc): (&B::Cont, &B::Disc),
                   (t, r, x): (f64, f64, &SVector<f64, N>)| {
        let prev = (t > 0.0).then(|| {
            let ev = block.eval(cont, disc, r, x);
            let o = block.output(cont, disc, r, x, &ev);
            (o.region + 1, o.ref_region + 1)
        });
        sample_refusal(block, spec, (cont, disc), (t, r, x), prev, e)
    };

    let Some(mut ip) = spec.partition.classify(&x) else {
        let st = outside(
            0.0,
            OutsideState::Plant,
            x.as_slice(),
            None,
            &spec.partition,
        );
        return end(st, crossings, chatter);
    };
    let r0 = sig.value(0.0);
    if let Err(e) = block.sample(&mut cont, &mut disc, dt, r0, &x) {
        return end(
            stop_of(e, (&cont, &disc), (0.0, r0, &x)),
            crossings,
            chatter,
        );
    }
    let ev = block.eval(&cont, &disc, r0, &x);
    rec.record(&sample(
        0.0,
        r0,
        &x,
        &block.output(&cont, &disc, r0, &x, &ev),
    ));

    let mut t = 0.0f64;
    let mut t_disc = 0.0f64; // time of the last Block::sample
    let mut k_next = 1usize; // next sample to record
    let mut h = dt;
    let mut fsal: Option<(SVector<f64, N>, B::Cont)> = None;
    let mut used: u64 = 0;
    let mut st = Step {
        kx: Vec::with_capacity(7),
        kc: Vec::with_capacity(7),
        x1: x,
        c1: cont.clone(),
        err: 0.0,
    };
    let tiny = |t: f64| 1e-12 * t.abs().max(1.0);
    let t_last = spec.steps as f64 * dt;

    while k_next <= spec.steps {
        let t_sample = k_next as f64 * dt;
        let at_samples = block.needs_samples(&disc);
        let horizon = if at_samples { t_sample } else { t_last };
        let brk = sig.next_break(t).filter(|&b| b < horizon);
        let t_stop = brk.unwrap_or(horizon);
        let stop_is_sample = at_samples && brk.is_none();
        let held = sig.piecewise_constant();
        let r_held = sig.value_after(t);
        let rf = |s: f64| if held { r_held } else { sig.value(s) };
        let gap = t_stop - t;
        let reached;
        if gap <= tiny(t) {
            t = t_stop;
            fsal = None;
            reached = true;
        } else {
            used += 1;
            if used > max_steps {
                return end(
                    RunStatus::BudgetExhausted { t, steps: used - 1 },
                    crossings,
                    chatter,
                );
            }
            let clipped = h >= gap - tiny(t);
            let hh = if clipped { gap } else { h };
            if hh < 1e-14 * t.abs().max(1.0) {
                return end(RunStatus::StepSizeUnderflow { t }, crossings, chatter);
            }
            let disc_now = disc.clone();
            let f = |s: f64, x: &SVector<f64, N>, c: &B::Cont| {
                let r = rf(s);
                let ev = block.eval(c, &disc_now, r, x);
                (
                    spec.plant.derivative(ip, x, block.u(&ev)),
                    block.derivative(c, &disc_now, r, x, &ev),
                )
            };
            let k1 = fsal.take();
            let k1_keep = k1.clone();
            dp_step(&f, t, &x, &cont, hh, k1, rtol, atol, &mut st);
            if st.err.is_nan() || st.err > 1.0 {
                h = if st.err.is_finite() {
                    hh * (0.9 * st.err.powf(-0.2)).clamp(0.1, 0.9)
                } else {
                    hh * 0.1
                };
                fsal = k1_keep;
                continue;
            }
            if !finite(&st.x1) {
                return end(RunStatus::Diverged { t }, crossings, chatter);
            }
            let g = |x: &SVector<f64, N>, c: &B::Cont| {
                let gp = regions.get(ip).map_or(1.0, |r| r.margin(x));
                gp.max(block.event_margin(c, &disc_now, x))
            };
            let mut h_used = hh;
            let mut end_time = if clipped { t_stop } else { t + hh };
            let mut full = true;
            let event = g(&st.x1, &st.c1) > 0.0;
            if event {
                // Regula falsi on the step size for the first zero of g.
                let (mut lo, mut hi) = (0.0, hh);
                let (mut glo, mut ghi) = (g(&x, &cont), g(&st.x1, &st.c1));
                let mut side = 0i32;
                let mut trial = Step {
                    kx: Vec::with_capacity(7),
                    kc: Vec::with_capacity(7),
                    x1: x,
                    c1: cont.clone(),
                    err: 0.0,
                };
                let k1 = (st.kx[0], st.kc[0].clone());
                for _ in 0..200 {
                    if hi - lo <= 1e-13 {
                        break;
                    }
                    used += 1;
                    if used > max_steps {
                        return end(
                            RunStatus::BudgetExhausted { t, steps: used - 1 },
                            crossings,
                            chatter,
                        );
                    }
                    let mid = if (ghi - glo).abs() > 0.0 {
                        (lo - glo * (hi - lo) / (ghi - glo))
                            .clamp(lo + 1e-3 * (hi - lo), hi - 1e-3 * (hi - lo))
                    } else {
                        0.5 * (lo + hi)
                    };
                    dp_step(
                        &f,
                        t,
                        &x,
                        &cont,
                        mid,
                        Some(k1.clone()),
                        rtol,
                        atol,
                        &mut trial,
                    );
                    let gm = g(&trial.x1, &trial.c1);
                    if gm > 0.0 {
                        hi = mid;
                        ghi = gm;
                        if side == 1 {
                            glo *= 0.5;
                        }
                        side = 1;
                    } else {
                        lo = mid;
                        glo = gm;
                        if side == -1 {
                            ghi *= 0.5;
                        }
                        side = -1;
                    }
                }
                if hi < hh {
                    dp_step(&f, t, &x, &cont, hi, Some(k1), rtol, atol, &mut st);
                    h_used = hi;
                    end_time = t + hi;
                    full = false;
                }
            }
            reached = clipped && full;
            // The samples inside the step, from the dense output, each recorded as the
            // controller's output after its discrete logic on copies of the interpolated
            // state. A sample where the logic runs for real is recorded below instead.
            while k_next <= spec.steps && !(stop_is_sample && reached) {
                let tk = k_next as f64 * dt;
                if tk > end_time + tiny(end_time) {
                    break;
                }
                let (xk, ck) = if tk >= end_time - tiny(end_time) {
                    (st.x1, st.c1.clone())
                } else {
                    dense(&st, &x, &cont, h_used, (tk - t) / h_used)
                };
                let r = sig.value(tk);
                let mut c2 = ck.clone();
                let mut d2 = disc.clone();
                let since = tk - t_disc;
                let ok = since > 0.0 && block.sample(&mut c2, &mut d2, since, r, &xk).is_ok();
                let (c2, d2) = if ok { (&c2, &d2) } else { (&ck, &disc) };
                let ev = block.eval(c2, d2, r, &xk);
                rec.record(&sample(tk, r, &xk, &block.output(c2, d2, r, &xk, &ev)));
                k_next += 1;
            }
            if !event {
                let fac = (0.9 * st.err.max(1e-10).powf(-0.2)).clamp(0.2, 5.0);
                h = if clipped { h.max(hh * fac) } else { hh * fac };
            }
            t = end_time;
            x = st.x1;
            cont = st.c1.clone();
            block.constrain(&mut cont);
            fsal = (!event).then(|| (st.kx[6], st.kc[6].clone()));
            if event {
                if regions.get(ip).is_none_or(|r| r.margin(&x) > 0.0) {
                    let next = regions
                        .iter()
                        .enumerate()
                        .position(|(j, r)| j != ip && r.contains(&x))
                        .or_else(|| spec.partition.classify(&x));
                    match next {
                        Some(j) => {
                            chatter.located_crossings += 1;
                            if crossings.len() < MAX_KEPT_CROSSINGS {
                                crossings.push(Crossing {
                                    t,
                                    from: ip + 1,
                                    to: j + 1,
                                });
                            }
                            // The sample interval [k dt, (k + 1) dt) of the crossing.
                            let k = (t / dt).floor().max(0.0) as u64;
                            crossed = if crossed.0 == k {
                                (k, crossed.1 + 1)
                            } else {
                                (k, 1)
                            };
                            if crossed.1 > max_crossings {
                                chatter.stop = Some(CrossingStop {
                                    t_sample: k as f64 * dt,
                                    t,
                                    crossings: crossed.1 as u64,
                                    from: ip + 1,
                                    to: j + 1,
                                    x: x.as_slice().to_vec(),
                                });
                                chatter.chattering = true;
                                let status = RunStatus::Chattering {
                                    t,
                                    events: crossed.1,
                                };
                                return end(status, crossings, chatter);
                            }
                            ip = j;
                        }
                        None => {
                            let left = Some(ip + 1);
                            let st = outside(
                                t,
                                OutsideState::Plant,
                                x.as_slice(),
                                left,
                                &spec.partition,
                            );
                            return end(st, crossings, chatter);
                        }
                    }
                }
                if t > t_disc {
                    let r = sig.value(t);
                    if let Err(e) = block.sample(&mut cont, &mut disc, t - t_disc, r, &x) {
                        return end(stop_of(e, (&cont, &disc), (t, r, &x)), crossings, chatter);
                    }
                    t_disc = t;
                }
            }
        }
        if reached && stop_is_sample {
            let r = sig.value(t);
            if t > t_disc {
                if let Err(e) = block.sample(&mut cont, &mut disc, t - t_disc, r, &x) {
                    return end(stop_of(e, (&cont, &disc), (t, r, &x)), crossings, chatter);
                }
                t_disc = t;
            }
            let ev = block.eval(&cont, &disc, r, &x);
            let out = block.output(&cont, &disc, r, &x, &ev);
            if !finite(&out.xm) {
                return end(RunStatus::Diverged { t }, crossings, chatter);
            }
            rec.record(&sample(t, r, &x, &out));
            k_next += 1;
            fsal = None;
        }
        if reached {
            // r may jump here: the next step starts afresh.
            fsal = None;
        }
    }
    end(RunStatus::Completed, crossings, chatter)
}
