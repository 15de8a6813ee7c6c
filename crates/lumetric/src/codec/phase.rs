//! N-step phase shifting with temporal phase unwrapping over a ladder of fringe counts.
//!
//! # Patterns
//!
//! Along the coded axis of a projector `size` pixels long, a fringe count `t`
//! has the phase `φ_t(x) = t · (2π·(x + ½)/size − π)`: one period (`t = 1`)
//! spans the whole axis once, from −π at its left edge to π at its right edge,
//! so it needs no unwrapping. Step `k` of `N` shows
//! `I_k = 127.5 + 127.5·cos(φ + 2πk/N)`.
//!
//! # Decoding
//!
//! With `S = Σ I_k sin δ_k` and `C = Σ I_k cos δ_k` (δ_k = 2πk/N), the wrapped
//! phase is `φ = atan2(−S, C)`, the modulation `B = (2/N)·√(S² + C²)`, the
//! offset `A = mean(I_k)`, and the perceived peak-to-peak intensity `I_pp = 2B`.
//!
//! Temporal unwrapping (Saldner & Huntley): `Φ_0 = φ_0`, and for each next
//! fringe count `Φ_k = φ_k + 2π·round((t_k/t_{k−1}·Φ_{k−1} − φ_k)/2π)`. This is
//! the forward-exponential rule for the ladder 1, 2, 4, …, and the general
//! multi-frequency rule for any increasing ladder that starts at one period
//! (e.g. 1, 8, 64). The unwrapped phase of the highest count gives the
//! sub-pixel projector coordinate `x = (Φ/t + π)·size/(2π) − ½`.
//!
//! A pixel is [`Status::Valid`] unless
//! - a sample is at the sensor's maximum: [`Status::Saturated`];
//! - the modulation B of some fringe count is below `min_modulation` (grey
//!   levels): [`Status::LowContrast`];
//! - some ladder step's rounding residual `|t_k/t_{k−1}·Φ_{k−1} − Φ_k|` exceeds
//!   `max_unwrap_residual_rad`: the steps disagree on the fringe order,
//!   [`Status::Unwrap`];
//! - the unwrapped phase lies outside the projector (`|Φ| ≥ t·π`): near the
//!   projector's edges noise can carry the circular one-period phase across ±π,
//!   [`Status::OutOfRange`].

use std::f64::consts::{PI, TAU};

use rayon::prelude::*;

use super::{Axis, Codec, Correspondence, DecodeError, FrameKind, Status};
use crate::frames::FrameStack;
use crate::image::Image;

/// The projected phase at projector coordinate `x` (pixel centres at integers)
/// for `periods` fringes across an axis of `size` pixels.
#[must_use]
#[inline]
pub fn projector_phase(x: f64, size: u32, periods: u32) -> f64 {
    f64::from(periods) * (TAU * (x + 0.5) / f64::from(size.max(1)) - PI)
}

/// Inverse of [`projector_phase`]: the projector coordinate of an unwrapped phase.
#[must_use]
#[inline]
pub fn phase_to_coordinate(unwrapped: f64, size: u32, periods: u32) -> f64 {
    (unwrapped / f64::from(periods.max(1)) + PI) * f64::from(size) / TAU - 0.5
}

/// The sums of N-step phase shifting for a fixed N: evaluates the wrapped
/// phase, modulation and offset of `N` samples.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseStepper {
    cos: Vec<f32>,
    sin: Vec<f32>,
}

impl PhaseStepper {
    /// For `steps` equally spaced shifts `δ_k = 2πk/N`.
    #[must_use]
    pub fn new(steps: u32) -> Self {
        let n = steps.max(1);
        let d = |k: u32| TAU * f64::from(k) / f64::from(n);
        Self { cos: (0..n).map(|k| d(k).cos() as f32).collect(), sin: (0..n).map(|k| d(k).sin() as f32).collect() }
    }

    /// Number of steps.
    #[must_use]
    pub fn steps(&self) -> usize {
        self.cos.len()
    }

    /// `(φ, B, A)` of one pixel's samples `I_0 … I_{N−1}`: the wrapped phase in
    /// (−π, π], the modulation and the offset, in the samples' units.
    #[must_use]
    #[inline]
    pub fn eval(&self, samples: &[f32]) -> (f32, f32, f32) {
        let (mut s, mut c, mut a) = (0f32, 0f32, 0f32);
        for ((&v, &cs), &sn) in samples.iter().zip(&self.cos).zip(&self.sin) {
            s += v * sn;
            c += v * cs;
            a += v;
        }
        let n = self.cos.len() as f32;
        ((-s).atan2(c), 2.0 / n * (s * s + c * c).sqrt(), a / n)
    }
}

/// One unwrapping step: the unwrapped phase of fringe count `t_k` from the
/// unwrapped phase `prev` of `t_{k−1}` and the wrapped phase `wrapped` of `t_k`,
/// with `ratio = t_k / t_{k−1}`. Returns `(Φ_k, residual)`, where the residual
/// is what rounding removed (|residual| ≤ π; large means the steps disagree).
#[must_use]
#[inline]
pub fn unwrap_step(prev: f64, ratio: f64, wrapped: f64) -> (f64, f64) {
    let e = ratio * prev - wrapped;
    let m = (e / TAU).round();
    (wrapped + TAU * m, e - TAU * m)
}

/// The forward-exponential ladder `1, 2, 4, …, top` (`top` a power of two).
pub fn exponential_ladder(top: u32) -> Result<Vec<u32>, DecodeError> {
    if top == 0 || !top.is_power_of_two() {
        return Err(DecodeError::Parameter {
            name: "ladder", why: format!("top {top}, expected a power of two ≥ 1")
        });
    }
    Ok((0..=top.trailing_zeros()).map(|k| 1 << k).collect())
}

/// Decoding thresholds of the phase codec.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseThresholds {
    /// Smallest modulation B (grey levels) at every fringe count. Default 5.
    pub min_modulation: f32,
    /// Largest unwrapping residual (rad) at any ladder step. Default π/2.
    pub max_unwrap_residual_rad: f32,
}

impl Default for PhaseThresholds {
    fn default() -> Self {
        Self { min_modulation: 5.0, max_unwrap_residual_rad: std::f32::consts::FRAC_PI_2 }
    }
}

/// The N-step phase codec over a ladder of fringe counts.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseCode {
    width: u32,
    height: u32,
    axis: Axis,
    steps: u32,
    ladder: Vec<u32>,
    /// Decoding thresholds.
    pub thresholds: PhaseThresholds,
}

/// Everything phase decoding measures per camera pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct PhaseMaps {
    /// Wrapped phase per fringe count of the ladder, rad.
    pub wrapped: Vec<Image<f32>>,
    /// Modulation B per fringe count, grey levels (`I_pp = 2B`).
    pub modulation: Vec<Image<f32>>,
    /// Unwrapped phase of the highest fringe count, rad (NaN where invalid).
    pub unwrapped: Image<f32>,
    /// Offset A of the highest fringe count, grey levels.
    pub offset: Image<f32>,
    /// [`Status`] per pixel.
    pub status: Image<u8>,
    /// Largest unwrapping residual over the ladder, rad.
    pub unwrap_residual: Image<f32>,
}

impl PhaseCode {
    /// A codec for a `width` × `height` projector, coding `axis` with `steps`
    /// shifts per fringe count over `ladder` (increasing, starting at 1).
    pub fn new(width: u32, height: u32, axis: Axis, steps: u32, ladder: Vec<u32>) -> Result<Self, DecodeError> {
        if width == 0 || height == 0 {
            return Err(DecodeError::Parameter {
                name: "projector size",
                why: format!("{width}x{height}, expected > 0"),
            });
        }
        if steps < 3 {
            return Err(DecodeError::Parameter { name: "steps", why: format!("{steps}, expected at least 3") });
        }
        if ladder.first() != Some(&1) {
            return Err(DecodeError::Parameter {
                name: "ladder",
                why: format!("{ladder:?}, expected it to start at 1 period (the phase that needs no unwrapping)"),
            });
        }
        if ladder.windows(2).any(|w| w[1] <= w[0]) {
            return Err(DecodeError::Parameter {
                name: "ladder",
                why: format!("{ladder:?}, expected increasing fringe counts"),
            });
        }
        let size = if axis == Axis::X { width } else { height };
        if let Some(&top) = ladder.last() {
            if 2 * top > size {
                return Err(DecodeError::Parameter {
                    name: "ladder",
                    why: format!("{top} periods over {size} px is under 2 px per period, expected at least 2"),
                });
            }
        }
        Ok(Self { width, height, axis, steps, ladder, thresholds: PhaseThresholds::default() })
    }

    /// The coded axis.
    #[must_use]
    pub fn axis(&self) -> Axis {
        self.axis
    }

    /// Steps per fringe count.
    #[must_use]
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// The ladder of fringe counts.
    #[must_use]
    pub fn ladder(&self) -> &[u32] {
        &self.ladder
    }

    /// Projector pixels along the coded axis.
    #[must_use]
    pub fn axis_size(&self) -> u32 {
        if self.axis == Axis::X {
            self.width
        } else {
            self.height
        }
    }

    /// Frame indices: `index[k][j]` is step `j` of fringe count `ladder[k]`.
    fn plan(&self, kinds: &[FrameKind], n_frames: usize) -> Result<Vec<Vec<usize>>, DecodeError> {
        if kinds.len() != n_frames {
            return Err(DecodeError::FrameCount { got: n_frames, want: kinds.len() });
        }
        let axis_name = if self.axis == Axis::X { "x" } else { "y" };
        self.ladder
            .iter()
            .map(|&periods| {
                (0..self.steps)
                    .map(|step| {
                        let k = FrameKind::Phase { axis: self.axis, periods, step, steps: self.steps };
                        kinds.iter().position(|q| *q == k).ok_or_else(|| DecodeError::MissingFrame {
                            what: format!("phase {axis_name} {periods} periods step {step} of {}", self.steps),
                        })
                    })
                    .collect()
            })
            .collect()
    }

    /// Decodes the phase maps of a capture whose frame `i` is of kind `kinds[i]`.
    pub fn decode_phase(&self, frames: &FrameStack, kinds: &[FrameKind]) -> Result<PhaseMaps, DecodeError> {
        let plan = self.plan(kinds, frames.len())?;
        Ok(match frames {
            FrameStack::U8(f) => self.decode_stack(&plan, f, 255.0),
            FrameStack::U16(f) => self.decode_stack(&plan, f, 65535.0),
        })
    }

    fn decode_stack<T: Copy + Send + Sync + Into<f32>>(
        &self,
        plan: &[Vec<usize>],
        frames: &[Image<T>],
        max: f32,
    ) -> PhaseMaps {
        let (w, h) = frames[0].size();
        let nf = self.ladder.len();
        let ns = self.steps as usize;
        let stepper = PhaseStepper::new(self.steps);
        let t = self.thresholds;
        // Unwrapped phases of the top count lie in [−t·π, t·π) on the projector.
        let top_phase = f64::from(*self.ladder.last().unwrap_or(&1)) * PI;
        let mut wrapped: Vec<Image<f32>> = (0..nf).map(|_| Image::new(w, h, 0.0)).collect();
        let mut modulation: Vec<Image<f32>> = (0..nf).map(|_| Image::new(w, h, 0.0)).collect();
        let mut unwrapped = Image::new(w, h, 0.0f32);
        let mut offset = Image::new(w, h, 0.0f32);
        let mut status = Image::new(w, h, 0u8);
        let mut residual = Image::new(w, h, 0.0f32);
        {
            // Row views of every per-frequency output, so rows can be filled in parallel.
            let mut wr: Vec<Vec<&mut [f32]>> =
                wrapped.iter_mut().map(|m| m.as_mut_slice().chunks_mut(w).collect()).collect();
            let mut mr: Vec<Vec<&mut [f32]>> =
                modulation.iter_mut().map(|m| m.as_mut_slice().chunks_mut(w).collect()).collect();
            let mut rows: Vec<RowOuts<'_>> =
                (0..h).map(|_| (Vec::with_capacity(nf), Vec::with_capacity(nf))).collect::<Vec<_>>();
            for k in 0..nf {
                for (y, (wv, mv)) in wr[k].drain(..).zip(mr[k].drain(..)).enumerate() {
                    rows[y].0.push(wv);
                    rows[y].1.push(mv);
                }
            }
            rows.into_par_iter()
                .zip(unwrapped.as_mut_slice().par_chunks_mut(w))
                .zip(offset.as_mut_slice().par_chunks_mut(w))
                .zip(status.as_mut_slice().par_chunks_mut(w).zip(residual.as_mut_slice().par_chunks_mut(w)))
                .enumerate()
                .for_each(|(y, ((((mut wrow, mut mrow), urow), orow), (srow, rrow)))| {
                    let mut samples = vec![0f32; ns];
                    let mut phi = vec![0f32; nf];
                    for x in 0..w {
                        let mut saturated = false;
                        let mut low = false;
                        for k in 0..nf {
                            for (j, s) in samples.iter_mut().enumerate() {
                                let v: f32 = frames[plan[k][j]].row(y)[x].into();
                                saturated |= v >= max;
                                *s = v;
                            }
                            let (p, b, a) = stepper.eval(&samples);
                            wrow[k][x] = p;
                            mrow[k][x] = b;
                            phi[k] = p;
                            low |= b < t.min_modulation;
                            if k + 1 == nf {
                                orow[x] = a;
                            }
                        }
                        let (u, worst) = unwrap_ladder(&self.ladder, &phi);
                        rrow[x] = worst as f32;
                        // The one-period phase is circular: near the projector's edges noise can
                        // carry it across ±π, which puts the decoded coordinate a whole axis away.
                        let inside = u >= -top_phase && u < top_phase;
                        let st = if saturated {
                            Status::Saturated
                        } else if low {
                            Status::LowContrast
                        } else if worst > f64::from(t.max_unwrap_residual_rad) {
                            Status::Unwrap
                        } else if !inside {
                            Status::OutOfRange
                        } else {
                            Status::Valid
                        };
                        srow[x] = st as u8;
                        urow[x] = if st == Status::Valid { u as f32 } else { f32::NAN };
                    }
                });
        }
        PhaseMaps { wrapped, modulation, unwrapped, offset, status, unwrap_residual: residual }
    }

    /// The correspondence of decoded phase maps: the sub-pixel projector coordinate
    /// along the coded axis. Quality is the top fringe count's modulation B, texture
    /// its offset A.
    #[must_use]
    pub fn correspondence(&self, maps: &PhaseMaps) -> Correspondence {
        let size = self.axis_size();
        let top = *self.ladder.last().unwrap_or(&1);
        let coord = maps.unwrapped.map(|&u| {
            if u.is_finite() {
                phase_to_coordinate(f64::from(u), size, top) as f32
            } else {
                f32::NAN
            }
        });
        let (proj_x, proj_y) = if self.axis == Axis::X { (Some(coord), None) } else { (None, Some(coord)) };
        Correspondence {
            proj_x,
            proj_y,
            status: maps.status.clone(),
            quality: maps.modulation.last().cloned().unwrap_or_else(|| Image::new(0, 0, 0.0)),
            texture: maps.offset.clone(),
            projector_size: (self.width, self.height),
        }
    }
}

/// One camera row of every per-frequency output: (wrapped phases, modulations).
type RowOuts<'a> = (Vec<&'a mut [f32]>, Vec<&'a mut [f32]>);

/// Unwraps one pixel's wrapped phases over the ladder: `(Φ_top, worst |residual|)`.
#[must_use]
#[inline]
pub fn unwrap_ladder(ladder: &[u32], wrapped: &[f32]) -> (f64, f64) {
    let mut u = f64::from(wrapped[0]);
    let mut worst = 0f64;
    for k in 1..ladder.len().min(wrapped.len()) {
        let ratio = f64::from(ladder[k]) / f64::from(ladder[k - 1]);
        let (next, r) = unwrap_step(u, ratio, f64::from(wrapped[k]));
        u = next;
        worst = worst.max(r.abs());
    }
    (u, worst)
}

impl Codec for PhaseCode {
    fn name(&self) -> &'static str {
        "phase"
    }

    fn projector_size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// For each fringe count of the ladder, lowest first, every step in order.
    fn frames(&self) -> Vec<FrameKind> {
        self.ladder
            .iter()
            .flat_map(|&periods| {
                (0..self.steps).map(move |step| FrameKind::Phase { axis: self.axis, periods, step, steps: self.steps })
            })
            .collect()
    }

    fn pattern(&self, kind: &FrameKind) -> Image<u8> {
        super::render_pattern(kind, self.width, self.height)
    }

    fn decode(&self, frames: &FrameStack, kinds: &[FrameKind]) -> Result<Correspondence, DecodeError> {
        let maps = self.decode_phase(frames, kinds)?;
        Ok(self.correspondence(&maps))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn stepper_recovers_phase_modulation_and_offset(phi in -3.1f32..3.1, b in 1f32..120.0, a in 0f32..130.0, n in 3u32..13) {
            let st = PhaseStepper::new(n);
            let samples: Vec<f32> = (0..n).map(|k| a + b * (phi + std::f32::consts::TAU * k as f32 / n as f32).cos()).collect();
            let (p, bb, aa) = st.eval(&samples);
            prop_assert!((p - phi).abs() < 1e-4, "phase {p} vs {phi}");
            prop_assert!((bb - b).abs() < 1e-3 * b.max(1.0));
            prop_assert!((aa - a).abs() < 1e-3 * a.max(1.0));
            // An offset added to every sample leaves the phase alone.
            let shifted: Vec<f32> = samples.iter().map(|v| v + 17.0).collect();
            prop_assert!((st.eval(&shifted).0 - p).abs() < 1e-4);
        }

        #[test]
        fn wrap_of_unwrap_is_the_wrapped_phase(x in 0f64..1023.0, top_log in 0u32..7) {
            let ladder = exponential_ladder(1 << top_log).unwrap();
            let wrapped: Vec<f32> = ladder.iter().map(|&t| {
                let p = projector_phase(x, 1024, t);
                (p.sin().atan2(p.cos())) as f32
            }).collect();
            let (u, worst) = unwrap_ladder(&ladder, &wrapped);
            let top = *ladder.last().unwrap();
            prop_assert!((u - projector_phase(x, 1024, top)).abs() < 1e-4);
            prop_assert!(worst < 1e-4);
            prop_assert!((phase_to_coordinate(u, 1024, top) - x).abs() < 1e-3);
            let w = u.sin().atan2(u.cos()) as f32;
            prop_assert!((w - wrapped[wrapped.len() - 1]).abs() < 1e-4 || (w.abs() - std::f32::consts::PI).abs() < 1e-4);
        }
    }

    #[test]
    fn the_seeds_three_step_formula_agrees() {
        // The seed's φ = atan(√3 (I2 − I3) / (2 I1 − I2 − I3)) with I_k = A + B·cos(φ + δ_k),
        // δ = 0, 2π/3, 4π/3, evaluates to −φ: the seed shifts the other way. Same maths.
        let st = PhaseStepper::new(3);
        let phi = 0.7f32;
        let i: Vec<f32> = (0..3).map(|k| 100.0 + 50.0 * (phi + std::f32::consts::TAU * k as f32 / 3.0).cos()).collect();
        let seed = (3f32.sqrt() * (i[1] - i[2])).atan2(2.0 * i[0] - i[1] - i[2]);
        assert!((st.eval(&i).0 + seed).abs() < 1e-5, "{} vs {seed}", st.eval(&i).0);
    }

    #[test]
    fn ideal_patterns_decode_to_the_projector_coordinate() {
        for ladder in [vec![1, 2, 4, 8, 16, 32, 64], vec![1, 8, 64]] {
            let codec = PhaseCode::new(1024, 16, Axis::X, 3, ladder).unwrap();
            let kinds = codec.frames();
            // A camera that sees the projector at 80 % of its range plus 20 grey levels.
            let frames = FrameStack::U8(
                codec.patterns().iter().map(|p| p.map(|&v| (f32::from(v) * 0.8 + 20.0) as u8)).collect(),
            );
            let corr = codec.decode(&frames, &kinds).unwrap();
            let px = corr.proj_x.as_ref().unwrap();
            for x in (0..1024).step_by(7) {
                assert_eq!(corr.status[(x, 5)], Status::Valid as u8, "x {x}");
                // 8-bit rounding of the patterns costs about 1/255 rad of phase.
                let err = (px[(x, 5)] - x as f32).abs();
                assert!(err < 0.05, "x {x}: {}", px[(x, 5)]);
            }
        }
    }

    #[test]
    fn bad_parameters_and_frames_are_errors() {
        assert!(PhaseCode::new(1024, 768, Axis::X, 2, vec![1, 2]).unwrap_err().to_string().contains("at least 3"));
        assert!(PhaseCode::new(1024, 768, Axis::X, 3, vec![2, 4]).unwrap_err().to_string().contains("start at 1"));
        assert!(PhaseCode::new(1024, 768, Axis::X, 3, vec![1, 4, 4]).unwrap_err().to_string().contains("increasing"));
        assert!(PhaseCode::new(64, 8, Axis::X, 3, vec![1, 64]).unwrap_err().to_string().contains("2 px per period"));
        assert!(exponential_ladder(48).is_err());
        let codec = PhaseCode::new(64, 8, Axis::X, 3, vec![1, 2, 4]).unwrap();
        let kinds = codec.frames();
        let pats = codec.patterns();
        let e = codec.decode(&FrameStack::U8(pats[..8].to_vec()), &kinds).unwrap_err();
        assert_eq!(e, DecodeError::FrameCount { got: 8, want: 9 });
        let mut bad = kinds.clone();
        bad[4] = FrameKind::White;
        let e = codec.decode(&FrameStack::U8(pats.clone()), &bad).unwrap_err();
        assert_eq!(e.to_string(), "the capture has no phase x 2 periods step 1 of 3 frame");
    }

    #[test]
    fn saturated_and_flat_pixels_are_masked() {
        let codec = PhaseCode::new(64, 4, Axis::X, 3, vec![1, 2, 4]).unwrap();
        let kinds = codec.frames();
        let mut pats = codec.patterns();
        // Column 0 flat (no modulation), column 1 saturated in every frame.
        for p in pats.iter_mut() {
            for y in 0..4 {
                p[(0, y)] = 90;
                p[(1, y)] = 255;
            }
        }
        let maps = codec.decode_phase(&FrameStack::U8(pats), &kinds).unwrap();
        assert_eq!(maps.status[(0, 2)], Status::LowContrast as u8);
        assert_eq!(maps.status[(1, 2)], Status::Saturated as u8);
        assert_eq!(maps.status[(30, 2)], Status::Valid as u8);
        assert!(maps.unwrapped[(0, 2)].is_nan());
    }
}
