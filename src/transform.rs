//! Fast trigonometric transforms over the rows of row-major 2-D arrays (rustdct), and the
//! transposes between them.
//!
//! All transforms are rustdct's unnormalised ones, for a row $x_0,\dots,x_{N-1}$:
//!
//! | kind | $X_k$ |
//! |---|---|
//! | DCT-I | $\tfrac12(x_0 + (-1)^kx_{N-1}) + \sum_{i=1}^{N-2}x_i\cos\frac{\pi ik}{N-1}$ |
//! | DCT-II | $\sum_i x_i\cos\frac{\pi k(2i+1)}{2N}$ |
//! | DCT-III | $\tfrac12 x_0 + \sum_{i\ge1} x_i\cos\frac{\pi i(2k+1)}{2N}$ |
//! | DST-I | $\sum_i x_i\sin\frac{\pi(i+1)(k+1)}{N+1}$ |
//! | DST-II | $\sum_i x_i\sin\frac{\pi(k+1)(2i+1)}{2N}$ |
//! | DST-III | $\tfrac12(-1)^k x_{N-1} + \sum_{i\le N-2} x_i\sin\frac{\pi(i+1)(2k+1)}{2N}$ |
//!
//! Each costs $O(N\log N)$; rows run in parallel (rayon) once the array is large.

use rayon::prelude::*;
use rustdct::DctPlanner;

/// Which transform to apply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    Dct1,
    Dct2,
    Dct3,
    Dst1,
    Dst2,
    Dst3,
}

/// Arrays smaller than this are transformed on the calling thread.
const PARALLEL_MIN: usize = 1 << 15;

fn for_rows(
    data: &mut [f64],
    len: usize,
    scratch: usize,
    f: impl Fn(&mut [f64], &mut [f64]) + Sync,
) {
    if data.len() >= PARALLEL_MIN {
        data.par_chunks_mut(len)
            .for_each_init(|| vec![0.0; scratch], |s, row| f(row, s));
    } else {
        let mut s = vec![0.0; scratch];
        for row in data.chunks_mut(len) {
            f(row, &mut s);
        }
    }
}

/// DST-I of every row, two rows per complex FFT.
///
/// For a row $x$ of length $L$ let $y = (0, x_0, \dots, x_{L-1}, 0, -x_{L-1}, \dots, -x_0)$
/// (length $2(L+1)$); then $\mathrm{FFT}(y)\_{k+1} = -2i\\,X_k$ with $X$ the DST-I of $x$,
/// purely imaginary for real $x$. For two rows $a$, $b$ the FFT of $y_a + i\\,y_b$ is
/// $-2i\\,A + 2B$: $A_k = -\tfrac12\operatorname{Im}$, $B_k = \tfrac12\operatorname{Re}$ of entry
/// $k+1$. rustdct's DST-I spends one such FFT on every row; this spends one on two.
fn dst1_paired(data: &mut [f64], len: usize) {
    use rustdct::rustfft::{num_complex::Complex, FftPlanner};
    let n = 2 * (len + 1);
    let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
    let scratch_len = fft.get_inplace_scratch_len();
    let work = |pair: &mut [f64], buf: &mut Vec<Complex<f64>>, scratch: &mut Vec<Complex<f64>>| {
        let (a, b) = pair.split_at_mut(len.min(pair.len()));
        let has_b = !b.is_empty();
        buf.clear();
        buf.resize(n, Complex::new(0.0, 0.0));
        for k in 0..len {
            let v = Complex::new(a[k], if has_b { b[k] } else { 0.0 });
            buf[k + 1] = v;
            buf[n - 1 - k] = -v;
        }
        fft.process_with_scratch(buf, scratch);
        for k in 0..len {
            a[k] = -0.5 * buf[k + 1].im;
        }
        if has_b {
            for k in 0..len {
                b[k] = 0.5 * buf[k + 1].re;
            }
        }
    };
    let init = || {
        (
            Vec::with_capacity(n),
            vec![Complex::new(0.0, 0.0); scratch_len],
        )
    };
    if data.len() >= PARALLEL_MIN {
        data.par_chunks_mut(2 * len)
            .for_each_init(init, |(buf, scratch), pair| work(pair, buf, scratch));
    } else {
        let (mut buf, mut scratch) = init();
        for pair in data.chunks_mut(2 * len) {
            work(pair, &mut buf, &mut scratch);
        }
    }
}

/// DCT-II, DST-II, DCT-III or DST-III of every row, two rows per complex FFT of the row
/// length (rustdct's conversion spends one on every row).
///
/// DCT-II (Makhoul): with $v_m = x_{2m}$, $v_{N-1-m} = x_{2m+1}$ and $V = \mathrm{FFT}(v)$,
/// $X_k = \operatorname{Re}(\omega_kV_k)$, $\omega_k = e^{-i\pi k/2N}$. Two real rows $a$, $b$
/// share the FFT of $v_a + iv_b = Z$: $V_a = \tfrac12(Z_k + \bar Z_{N-k})$,
/// $V_b = -\tfrac i2(Z_k - \bar Z_{N-k})$.
/// DCT-III is the transpose of DCT-II with $x_0$ halved: the FFT of
/// $h_k = \tfrac12\omega_k(x_k + ix_{N-k})$ ($h_0 = \tfrac12x_0$), read back in the order of
/// $v$. $h$ is Hermitian ($h_{N-k} = \bar h_k$), so its FFT is real and two rows share one
/// as $h_a + ih_b$.
/// DST-II of $x$ is DCT-II of $(-1)^ix_i$ read backwards; DST-III of $x$ is $(-1)^k$ times
/// DCT-III of $x$ reversed.
fn type23_paired(data: &mut [f64], len: usize, kind: Kind) {
    type State = (Vec<Complex<f64>>, Vec<Complex<f64>>, Vec<f64>);
    use rustdct::rustfft::{num_complex::Complex, FftPlanner};
    let n = len;
    let fft = FftPlanner::<f64>::new().plan_fft_forward(n);
    let scratch_len = fft.get_inplace_scratch_len();
    let tw: Vec<Complex<f64>> = (0..n)
        .map(|k| {
            let t = std::f64::consts::PI * k as f64 / (2 * n) as f64;
            Complex::new(t.cos(), -t.sin())
        })
        .collect();
    let dst = matches!(kind, Kind::Dst2 | Kind::Dst3);
    let type2 = matches!(kind, Kind::Dct2 | Kind::Dst2);
    let work = |pair: &mut [f64], state: &mut State| {
        let (buf, scratch, zero) = state;
        let (a, b) = pair.split_at_mut(n.min(pair.len()));
        // a lone last row is paired with zeros
        let b: &mut [f64] = if b.is_empty() {
            zero.clear();
            zero.resize(n, 0.0);
            zero
        } else {
            b
        };
        // every entry of buf is written before the FFT reads it
        buf.resize(n, Complex::new(0.0, 0.0));
        match (type2, dst) {
            (true, false) => type2_pair::<false>(a, b, buf, scratch, &*fft, &tw),
            (true, true) => type2_pair::<true>(a, b, buf, scratch, &*fft, &tw),
            (false, false) => type3_pair::<false>(a, b, buf, scratch, &*fft, &tw),
            (false, true) => type3_pair::<true>(a, b, buf, scratch, &*fft, &tw),
        }
    };
    let init = || -> State {
        (
            Vec::with_capacity(n),
            vec![Complex::new(0.0, 0.0); scratch_len],
            Vec::new(),
        )
    };
    if data.len() >= PARALLEL_MIN {
        data.par_chunks_mut(2 * len)
            .for_each_init(init, |state, pair| work(pair, state));
    } else {
        let mut state = init();
        for pair in data.chunks_mut(2 * len) {
            work(pair, &mut state);
        }
    }
}

type Cx = rustdct::rustfft::num_complex::Complex<f64>;

/// DCT-II (DST-II with `DST`) of the rows `a` and `b` through one FFT ([`type23_paired`]).
fn type2_pair<const DST: bool>(
    a: &mut [f64],
    b: &mut [f64],
    buf: &mut [Cx],
    scratch: &mut [Cx],
    fft: &dyn rustdct::rustfft::Fft<f64>,
    tw: &[Cx],
) {
    let n = a.len();
    // DST-II: the odd-indexed inputs change sign
    let odd = if DST { -1.0 } else { 1.0 };
    for m in 0..n.div_ceil(2) {
        buf[m] = Cx::new(a[2 * m], b[2 * m]);
    }
    for m in 0..n / 2 {
        buf[n - 1 - m] = Cx::new(odd * a[2 * m + 1], odd * b[2 * m + 1]);
    }
    fft.process_with_scratch(buf, scratch);
    // DST-II reads the spectrum backwards
    let at = |k: usize| if DST { n - 1 - k } else { k };
    a[at(0)] = buf[0].re;
    b[at(0)] = buf[0].im;
    // V_a, V_b are Hermitian: entries k and N - k from one pair of FFT values, and
    // Re(w_{N-k} conj(V)) = -Im(w_k V)
    for k in 1..=n / 2 {
        let (z, zc) = (buf[k], buf[n - k].conj());
        let wa = tw[k] * ((z + zc) * 0.5);
        let wb = tw[k] * ((z - zc) * Cx::new(0.0, -0.5));
        a[at(k)] = wa.re;
        b[at(k)] = wb.re;
        if n - k != k {
            a[at(n - k)] = -wa.im;
            b[at(n - k)] = -wb.im;
        }
    }
}

/// DCT-III (DST-III with `DST`) of the rows `a` and `b` through one FFT ([`type23_paired`]).
fn type3_pair<const DST: bool>(
    a: &mut [f64],
    b: &mut [f64],
    buf: &mut [Cx],
    scratch: &mut [Cx],
    fft: &dyn rustdct::rustfft::Fft<f64>,
    tw: &[Cx],
) {
    let n = a.len();
    // DST-III: the DCT-III of the reversed row
    let u = |j: usize| if DST { n - 1 - j } else { j };
    buf[0] = Cx::new(0.5 * a[u(0)], 0.5 * b[u(0)]);
    for k in 1..=n / 2 {
        let ha = tw[k] * Cx::new(a[u(k)], a[u(n - k)]) * 0.5;
        let hb = tw[k] * Cx::new(b[u(k)], b[u(n - k)]) * 0.5;
        buf[k] = Cx::new(ha.re - hb.im, ha.im + hb.re);
        if n - k != k {
            // h_{N-k} = conj(h_k)
            buf[n - k] = Cx::new(ha.re + hb.im, hb.re - ha.im);
        }
    }
    fft.process_with_scratch(buf, scratch);
    // in the order of v; DST-III: the odd-indexed outputs change sign
    let odd = if DST { -1.0 } else { 1.0 };
    for m in 0..n.div_ceil(2) {
        a[2 * m] = buf[m].re;
        b[2 * m] = buf[m].im;
    }
    for m in 0..n / 2 {
        a[2 * m + 1] = odd * buf[n - 1 - m].re;
        b[2 * m + 1] = odd * buf[n - 1 - m].im;
    }
}

/// Applies `kind` in place to every row (of `len` values) of `data`.
pub(crate) fn rows(data: &mut [f64], len: usize, kind: Kind) {
    if len == 0 || data.is_empty() {
        return;
    }
    debug_assert_eq!(data.len() % len, 0);
    let mut planner = DctPlanner::<f64>::new();
    match kind {
        Kind::Dst1 => dst1_paired(data, len),
        Kind::Dct1 => {
            let p = planner.plan_dct1(len);
            let n = p.get_scratch_len();
            for_rows(data, len, n, |r, s| p.process_dct1_with_scratch(r, s));
        }
        Kind::Dct2 | Kind::Dct3 | Kind::Dst2 | Kind::Dst3 => type23_paired(data, len, kind),
    }
}

/// The transpose of a row-major `height` x `width` array (rows of `width` values).
pub(crate) fn transposed(data: &[f64], width: usize, height: usize) -> Vec<f64> {
    let mut out = vec![0.0; data.len()];
    if !data.is_empty() {
        transpose::transpose(data, &mut out, width, height);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn naive(x: &[f64], kind: Kind) -> Vec<f64> {
        let n = x.len();
        let nf = n as f64;
        (0..n)
            .map(|k| {
                let kf = k as f64;
                (0..n)
                    .map(|i| {
                        let i_f = i as f64;
                        let w = match kind {
                            Kind::Dct1 => {
                                let c = (PI * i_f * kf / (nf - 1.0)).cos();
                                if i == 0 || i == n - 1 {
                                    0.5 * c
                                } else {
                                    c
                                }
                            }
                            Kind::Dct2 => (PI * kf * (2.0 * i_f + 1.0) / (2.0 * nf)).cos(),
                            Kind::Dct3 => {
                                let c = (PI * i_f * (2.0 * kf + 1.0) / (2.0 * nf)).cos();
                                if i == 0 {
                                    0.5 * c
                                } else {
                                    c
                                }
                            }
                            Kind::Dst1 => (PI * (i_f + 1.0) * (kf + 1.0) / (nf + 1.0)).sin(),
                            Kind::Dst2 => (PI * (kf + 1.0) * (2.0 * i_f + 1.0) / (2.0 * nf)).sin(),
                            Kind::Dst3 => {
                                let s = (PI * (i_f + 1.0) * (2.0 * kf + 1.0) / (2.0 * nf)).sin();
                                if i == n - 1 {
                                    0.5 * s
                                } else {
                                    s
                                }
                            }
                        };
                        w * x[i]
                    })
                    .sum()
            })
            .collect()
    }

    #[test]
    fn every_kind_matches_its_definition() {
        for kind in [
            Kind::Dct1,
            Kind::Dct2,
            Kind::Dct3,
            Kind::Dst1,
            Kind::Dst2,
            Kind::Dst3,
        ] {
            for n in [1usize, 2, 3, 5, 8, 13, 64] {
                if kind == Kind::Dct1 && n < 2 {
                    continue;
                }
                let rowsn = 3;
                let mut data: Vec<f64> = (0..n * rowsn)
                    .map(|i| ((i * 37 + 11) % 17) as f64 / 17.0 - 0.4)
                    .collect();
                let want: Vec<f64> = data.chunks(n).flat_map(|r| naive(r, kind)).collect();
                rows(&mut data, n, kind);
                for (a, b) in data.iter().zip(&want) {
                    assert!(
                        (a - b).abs() < 1e-12 * n as f64,
                        "{kind:?} n={n}: {a} vs {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn paired_rows_match_rustdct_row_by_row_in_parallel_too() {
        // an odd number of rows (the last one alone) above PARALLEL_MIN, even and odd lengths
        for n in [96usize, 97] {
            let nrows = 351;
            assert!(n * nrows >= PARALLEL_MIN);
            for kind in [Kind::Dct2, Kind::Dct3, Kind::Dst2, Kind::Dst3] {
                let mut data: Vec<f64> = (0..n * nrows)
                    .map(|i| (((i * 7919) % 1013) as f64 / 1013.0 - 0.5) * (1.0 + (i % 5) as f64))
                    .collect();
                let mut want = data.clone();
                let p = DctPlanner::<f64>::new().plan_dct2(n);
                let mut s = vec![0.0; p.get_scratch_len()];
                for r in want.chunks_mut(n) {
                    match kind {
                        Kind::Dct2 => p.process_dct2_with_scratch(r, &mut s),
                        Kind::Dct3 => p.process_dct3_with_scratch(r, &mut s),
                        Kind::Dst2 => p.process_dst2_with_scratch(r, &mut s),
                        _ => p.process_dst3_with_scratch(r, &mut s),
                    }
                }
                rows(&mut data, n, kind);
                let scale = want.iter().map(|v| v.abs()).fold(0.0, f64::max);
                for (i, (a, b)) in data.iter().zip(&want).enumerate() {
                    assert!(
                        (a - b).abs() < 1e-13 * scale,
                        "{kind:?} n={n} at {i}: {a} vs {b}"
                    );
                }
            }
        }
    }

    #[test]
    #[expect(
        clippy::float_cmp,
        reason = "a transpose moves values, it computes nothing"
    )]
    fn transpose_is_the_transpose() {
        let (w, h) = (5usize, 3usize);
        let a: Vec<f64> = (0..w * h).map(|i| i as f64).collect();
        let t = transposed(&a, w, h);
        for r in 0..h {
            for c in 0..w {
                assert_eq!(t[c * h + r], a[r * w + c]);
            }
        }
    }
}
